"""Public face of the environment's fused step kernels (used by :mod:`contirob_gym.envs`).

One step of :class:`~contirob_gym.envs.ContinuumFitEnv` or
:class:`~contirob_gym.envs.ContinuumFitVectorEnv` is a single compiled call: it adds the scaled
actions to the coefficients (clipped to the task's box), integrates every backbone with the
kinematics kernel and writes the objectives, the observation and, for the vector env, the rewards
and episode flags. The kernels are defined at the end of the private
:mod:`contirob_gym.kinematics._kernels`, next to the integrator they call, because numba's disk
cache does not notice a change in a kernel defined in another file. This module re-exports them
under public names; they are the compiled functions themselves (no Python wrapper, no input
checks: the callers pass validated, contiguous arrays of the documented shapes and dtypes).

========================  ==========================================================================
name                      kernel (see its docstring for the arguments)
========================  ==========================================================================
:data:`check_actions`     ``_kernels._env_check_actions``: first bad action of an acting row
:data:`advance`           ``_kernels._env_advance``: update, integrate and evaluate every row
:data:`advance_parallel`  ``_kernels._env_advance_parallel``: the same, chunks in threads (uncached)
:data:`vector_start`      ``_kernels._env_vector_start``: acting rows and their action check
:data:`vector_finish`     ``_kernels._env_vector_finish``: rewards, episode flags and info columns
:data:`vector_step`       ``_kernels._env_vector_step``: start, advance and finish in one call
:func:`gauss_basis`       Chebyshev basis at the Gauss points of every segment (cached, read-only)
========================  ==========================================================================
"""

from __future__ import annotations

from contirob_gym.kinematics import N_DIVISIONS, _kernels

__all__ = [
    "N_DIVISIONS",
    "advance",
    "advance_parallel",
    "check_actions",
    "gauss_basis",
    "vector_finish",
    "vector_start",
    "vector_step",
]

if _kernels._ENV_N_DIVISIONS != N_DIVISIONS:  # the kernels' compile-time division count
    raise ImportError(
        f"kinematics._kernels._ENV_N_DIVISIONS = {_kernels._ENV_N_DIVISIONS} differs from "
        f"kinematics.N_DIVISIONS = {N_DIVISIONS}"
    )

#: ``check_actions(actions, act) -> (kind, row, index)``: the first non-finite (kind 1) or
#: out-of-[-1, 1] (kind 2) entry of an acting row, ``(0, 0, 0)`` if none.
check_actions = _kernels._env_check_actions
#: ``advance(coeffs, actions, act, max_step, box, length, n_segments, stride, basis, seen, true,
#: tcp, cxs, cys, out_p, out_r, state, evals, success, obs)``: one step of every row, serial.
advance = _kernels._env_advance
#: :data:`advance` with the row chunks in parallel threads (bit-identical results). Not disk
#: cached (compiled in each process) and never to be called from a cached kernel.
advance_parallel = _kernels._env_advance_parallel
#: ``vector_start(actions, autoreset, act) -> (kind, row, index)``: ``act = ~autoreset``, then
#: :data:`check_actions`.
vector_start = _kernels._env_vector_start
#: ``vector_finish(act, state, success, evals, target, coeffs, elapsed, max_steps, autoreset,
#: floats, flags, ints, coeffs_out) -> pending``: rewards, step counts, termination, truncation,
#: the next step's autoresets and the info columns.
vector_finish = _kernels._env_vector_finish
#: ``vector_step(actions, autoreset, elapsed, max_steps, coeffs, act, max_step, box, length,
#: n_segments, stride, basis, seen, true, tcp, cxs, cys, out_p, out_r, state, evals, success,
#: target, obs, floats, flags, ints, coeffs_out) -> (kind, row, index, pending)``: the whole
#: single-thread vector step (:data:`vector_start`, :data:`advance`, :data:`vector_finish`).
vector_step = _kernels._env_vector_step
#: ``gauss_basis(n_segments, n_modes)``: ``T_i`` at the three Gauss-Legendre points of every
#: segment, shape ``(n_segments, 3, n_modes)`` (read-only, cached).
gauss_basis = _kernels.gauss_basis
