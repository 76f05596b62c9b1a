"""Issue 23's table, row by row: what a lab tried with its own measurements, and a test that the
behaviour is now what the user expects. Rows already covered elsewhere are named by
``path::test``; the tests in this file fill the gaps (real data, physics-made shapes instead of
the model's own, the mirror image of the largest deflection).

=====================================================  ===========================================
issue row (what the user tried)                        tests
=====================================================  ===========================================
1. ``identify(q[None], None, K=3, length=L)``, no      tests/test_measurements.py::
   tip tangent; a NaN tangent                          test_identify_without_a_tip_tangent;
                                                       here: test_a_missing_tangent_row_is_no_
                                                       tangent, test_a_nan_tip_tangent_is_refused_
                                                       with_a_message
2. 251 dense points, or 4 markers at their own arc     tests/test_measurements.py::
   lengths                                             test_dense_fbg_points_at_their_arc_lengths,
                                                       test_four_markers_at_their_own_arc_lengths;
                                                       here: test_dense_points_of_a_physics_shape_
                                                       reach_the_models_floor
3. markers mounted 8-25 mm off the centre line         tests/test_measurements.py::
                                                       test_marker_offsets_are_modelled; here:
                                                       test_marker_offsets_improve_the_tentacle_fit
4. a tangent of norm 5; points in mm with the length   tests/test_measurements.py::
   in m                                                test_tangent_of_norm_5_is_refused_naming_it,
                                                       test_mm_points_with_length_in_m_are_refused;
                                                       here: test_unit_mistakes_never_run_silently
5. data in the sensor's frame, a 15 mm base offset, a  tests/test_measurements.py::
   2 deg base tilt                                     test_base_offset_and_tilt_are_estimated,
                                                       test_data_in_the_sensor_frame_with_a_given_
                                                       base_rotation, test_a_rigid_base_transform_
                                                       is_absorbed_by_the_estimated_base; here:
                                                       test_base_pose_of_a_physics_shape_is_
                                                       recovered_to_the_floor
6. the length from summed chords (0.13 % long)         tests/test_measurements.py::
                                                       test_length_is_fitted_when_the_rod_stretches;
                                                       here: test_fitted_length_beats_the_summed_
                                                       chords_on_a_physics_shape
7. K = 7 with a 4-point mask                           tests/test_measurements.py::
                                                       test_k7_with_four_points_reaches_scipy_trf
8. ``Rod(outer_radius=np.array(...))``, s-dependent    tests/test_physics_geometry.py::
   tendon offsets, converging tendons,                 test_uniform_robots_keep_the_original_path_
   ``solve_statics(..., base_rotation=...)``           and_profiles_are_pointwise, test_small_tip_
                                                       load_matches_the_linear_cantilever,
                                                       test_converging_tendon_on_a_tapered_rod_
                                                       matches_energy_minimisation, test_general_
                                                       routing_function_reproduces_the_offset_
                                                       profile_and_the_helix, test_base_pose_is_a_
                                                       rigid_transform_with_rotated_gravity,
                                                       test_base_pose_hanging_rod_and_bad_rotation,
                                                       test_bad_geometry_is_refused_with_a_named_
                                                       error; here: test_an_array_radius_solves_
                                                       like_its_profile, test_the_tentacle_solves_
                                                       in_the_sensor_frame_with_a_tilted_base
9. the tentacle's largest deflection cold (and its     tests/test_physics_geometry.py::
   mirror image)                                       test_tentacle_large_deflection_solves_cold_
                                                       and_reports_continuation, test_ramp_of_all_
                                                       loads_rescues_a_failed_load_continuation;
                                                       here: test_the_mirror_image_of_the_largest_
                                                       deflection_solves_cold_and_mirrors,
                                                       test_every_tentacle_configuration_solves_cold
=====================================================  ===========================================
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import contirob_gym as cg
from contirob_gym.datasets.measured import load_measured
from contirob_gym.kinematics import division_poses
from contirob_gym.measurements import MeasurementFit, Measurements, evaluate
from contirob_gym.physics import (
    Robot,
    Rod,
    Tendon,
    piecewise_linear,
    sample_backbone,
    solve_statics,
    two_segment_robot,
)
from contirob_gym.physics.geometry import soromox_tentacle_robot

L = 0.25
C3 = np.array([[0.9, -0.2, 0.05], [0.4, 0.1, -0.03]])
TENTACLE = load_measured("soromox-tentacle")


@pytest.fixture(scope="module")
def fbg() -> tuple[float, np.ndarray, np.ndarray, float]:
    """An FBG-like reading of a physics-made shape: the two-segment robot bent by two tendons
    under gravity (so not a shape of the model), 251 points at equal arc lengths; with the
    model's floor (the RMS of the K = 5 fit with the true base pose and length) [m]."""
    robot = two_segment_robot()
    length = robot.rod.length
    res = solve_statics(
        robot,
        tensions=np.array([2.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
        gravity=np.array([0.0, 0.0, -9.81]),
    )
    s = np.linspace(0.0, length, 251)
    points, _ = sample_backbone(res, s)
    floor = cg.identify(Measurements(length=length, s=s, points=points), K=5)
    return length, s, points, float(floor.rms)


# --- row 1: no tangent -------------------------------------------------------------------------


def test_a_missing_tangent_row_is_no_tangent():
    """A NaN tangent row in a Measurements is *missing*: the fit is the no-tangent fit."""
    q, _ = division_poses(C3, L)
    s = L * np.arange(1, 9) / 8
    none = cg.identify(Measurements(length=L, s=s, points=q), K=3)
    nan = cg.identify(Measurements(length=L, s=s, points=q, tangents=np.full((1, 3), np.nan)), K=3)
    np.testing.assert_allclose(nan.coeffs, C3, atol=1e-8)
    np.testing.assert_array_equal(nan.coeffs, none.coeffs)
    assert nan.mse2 == 0.0 and nan.converged


def test_a_nan_tip_tangent_is_refused_with_a_message():
    """The 8-point form refuses a NaN tip tangent by name (``ideal_tcp=None`` is the way)."""
    q, _ = division_poses(C3, L)
    with pytest.raises(ValueError, match="ideal_tcp must be finite"):
        cg.identify(q[None], np.full((1, 3), np.nan), K=3, length=L)


# --- row 2: dense points ---------------------------------------------------------------------


def test_dense_points_of_a_physics_shape_reach_the_models_floor(fbg):
    """251 points of a Cosserat-rod shape: the fit converges, its floor is the model's
    (sub-millimetre, decreasing with K), and every point's arc length is its own."""
    length, s, points, floor = fbg
    assert 1e-6 < floor < 1e-3  # observed 0.24 mm at K = 5 on this 0.4 m robot
    k3 = cg.identify(Measurements(length=length, s=s, points=points), K=3)
    assert isinstance(k3, MeasurementFit) and k3.converged
    assert float(k3.rms) > floor  # more modes, a lower floor
    # the same points at the wrong (uniformly spaced 8-point) arc lengths fit worse
    sub = slice(31, None, 31)  # 8 of them, at s = 0.0496 .. 0.397 m, not i L / 8
    own = cg.identify(Measurements(length=length, s=s[sub], points=points[sub]), K=3)
    wrong = cg.identify(points[sub], None, K=3, length=length)
    assert float(own.rms) < 0.5 * float(wrong.rms)


# --- row 3: marker offsets ---------------------------------------------------------------------


def test_marker_offsets_improve_the_tentacle_fit():
    """The tentacle's markers sit 8-25 mm off the centre line: modelling their offsets divides
    the K = 3 shape fit's RMS marker error by about three (observed 6.8 mm against 21.2 mm on
    every other configuration)."""
    d = TENTACLE
    common = dict(length=d.length, s=d.marker_s, points=d.markers[::2],  # 11 of the 22
                  base_rotation=d.base_rotation, base_position=d.base_position)  # fmt: skip
    with_offsets = cg.identify(Measurements(**common, offsets=d.marker_offsets), K=3)
    without = cg.identify(Measurements(**common), K=3)
    assert with_offsets.converged.all() and without.converged.all()
    assert 1e3 * with_offsets.rms.mean() < 10.0
    assert with_offsets.rms.mean() < 0.5 * without.rms.mean()
    assert np.mean(with_offsets.rms < without.rms) >= 0.9  # nearly every configuration


# --- row 4: unit mistakes ----------------------------------------------------------------------


def test_unit_mistakes_never_run_silently():
    """A tangent of norm 5 and points in mm with the length in m raise before any fit, in the
    8-point form, with points at arc lengths, and in the tentacle's marker form."""
    q, t = division_poses(C3, L)
    s = L * np.arange(1, 9) / 8
    with pytest.raises(ValueError, match="norm 5"):
        cg.identify(q[None], 5 * t[None], K=3, length=L)
    with pytest.raises(ValueError, match="points in mm with the length in m"):
        cg.identify(1e3 * q[None], None, K=3, length=L, s=s)
    d = TENTACLE
    with pytest.raises(ValueError, match="points in mm with the length in m"):
        Measurements(length=d.length, s=d.marker_s, points=1e3 * np.asarray(d.markers),
                     offsets=d.marker_offsets)  # fmt: skip


# --- row 5: base pose --------------------------------------------------------------------------


def test_base_pose_of_a_physics_shape_is_recovered_to_the_floor(fbg):
    """The physics shape seen in a sensor frame with a 15 mm base offset and a 2 deg tilt: the
    fixed-base fit misses by millimetres, the estimated base brings it back to the model's
    floor, and the base position to well under a millimetre. The fit ends slightly below the
    floor (0.86 of it at K = 5): the tilt about the bending plane's normal trades with the
    shape model's misfit near the base, so the tilt itself is identified only to degrees."""
    length, s, points, floor = fbg
    rot = Rotation.from_rotvec(np.deg2rad(2.0) * np.array([0.6, 0.8, 0.0])).as_matrix()
    off = np.array([0.015, 0.0, 0.0])
    seen = points @ rot.T + off
    fixed = cg.identify(Measurements(length=length, s=s, points=seen), K=5)
    est = cg.identify(Measurements(length=length, s=s, points=seen, estimate_base="tilt"), K=5)
    assert float(fixed.rms) > 10 * floor
    assert 0.8 * floor < float(est.rms) <= 1.01 * floor
    np.testing.assert_allclose(est.base_position, off, atol=5e-4)  # observed 0.3 mm
    # the sensor's frame (tangent along +x), given as the base rotation: exactly the floor
    to_x = Rotation.from_rotvec([0.0, np.pi / 2, 0.0]).as_matrix()
    given = cg.identify(
        Measurements(length=length, s=s, points=points @ to_x.T, base_rotation=to_x), K=5
    )
    assert float(given.rms) == pytest.approx(floor, rel=1e-6)


# --- row 6: length -----------------------------------------------------------------------------


def test_fitted_length_beats_the_summed_chords_on_a_physics_shape(fbg):
    """A length 0.13 % too long (the issue's summed chords): the inextensible fit's floor rises,
    the fitted length (uniform stretch) recovers it and the length to about 1e-4."""
    length, s, points, floor = fbg
    nominal = 1.0013 * length
    sigma = s / length  # each grating keeps its fraction of the length
    fixed = cg.identify(Measurements(length=nominal, s=sigma * nominal, points=points), K=5)
    fitted = cg.identify(
        Measurements(length=nominal, s=sigma * nominal, points=points, fit_length=True), K=5
    )
    assert float(fixed.rms) > 1.5 * floor
    assert float(fitted.rms) <= 1.01 * floor
    assert float(fitted.length) == pytest.approx(length, rel=2e-4)


# --- row 8: real geometries --------------------------------------------------------------------


def test_an_array_radius_solves_like_its_profile():
    """``Rod(outer_radius=np.array([...]))`` (values at equally spaced s) is accepted and solves
    exactly like the same piecewise-linear profile."""
    length = 0.36
    radii = np.array([0.0154, 0.0122, 0.0090, 0.0069, 0.0048])
    kw = dict(length=length, youngs_modulus=3.15e5, shear_modulus=3.15e5 / 2.9, density=1320.0)
    as_array = Rod(outer_radius=radii, **kw)
    as_profile = Rod(outer_radius=piecewise_linear(np.linspace(0.0, length, 5), radii), **kw)
    offset = piecewise_linear((0.0, 0.3), (0.0114, 0.0025))  # converging
    out = []
    for rod in (as_array, as_profile):
        robot = Robot(rod=rod, tendons=(Tendon(offset=offset, angle=0.5, end=0.3),))
        out.append(solve_statics(robot, tensions=np.array([1.0]), gravity=(0.0, 0.0, -9.81)))
    assert np.linalg.norm(out[0].tip_position[:2]) > 0.01  # a real bend, not a trivial match
    np.testing.assert_allclose(out[0].positions, out[1].positions, atol=1e-12)


def test_the_tentacle_solves_in_the_sensor_frame_with_a_tilted_base():
    """``solve_statics(..., base_rotation=...)``: the tentacle hangs from its base in the
    measurement frame (tangent -z), the world-frame gravity is not rotated by hand, and a tilted
    base turns the whole solution rigidly when gravity is turned with it."""
    d = TENTACLE
    robot = soromox_tentacle_robot(d.robot)
    g = np.asarray(d.gravity)
    rb = np.asarray(d.base_rotation)
    res = solve_statics(robot, tensions=np.asarray(d.tensions[8]), gravity=g, base_rotation=rb)
    np.testing.assert_allclose(res.rotations[0], rb, atol=1e-15)
    assert res.tip_position[2] < -0.3  # hangs down
    tilt = Rotation.from_rotvec([0.02, -0.03, 0.0]).as_matrix()
    turned = solve_statics(robot, tensions=np.asarray(d.tensions[8]), gravity=tilt @ g,
                           base_rotation=tilt @ rb)  # fmt: skip
    np.testing.assert_allclose(turned.positions, res.positions @ tilt.T, atol=1e-10)


# --- row 9: the largest deflection cold ----------------------------------------------------------


def _nominal(taper: bool) -> Robot:
    p = TENTACLE.robot
    return soromox_tentacle_robot(
        p, youngs_modulus=p["young_modulus_nominal"], density=p["density_nominal"], taper=taper
    )


def _cold(robot: Robot, c: int):
    d = TENTACLE
    return solve_statics(
        robot,
        tensions=np.asarray(d.tensions[c]),
        gravity=np.asarray(d.gravity),
        base_rotation=np.asarray(d.base_rotation),
        base_position=np.asarray(d.base_position),
    )


@pytest.mark.parametrize("taper", [True, False])
def test_the_mirror_image_of_the_largest_deflection_solves_cold_and_mirrors(taper):
    """Configuration 7 (0.25 on tendon 2: the mirror image of configuration 3, which failed at
    200 iterations before continuation) solves cold and is the mirror image of configuration 3
    about the plane the two tendons are symmetric to."""
    d = TENTACLE
    assert np.array_equal(d.tensions[7], d.tensions[3][::-1])
    robot = _nominal(taper)
    three, seven = _cold(robot, 3), _cold(robot, 7)
    assert seven.continuation_steps > 0
    # tendons at 30 and 150 deg are mirror images under body x -> -x; in the measurement frame
    # that is the reflection of the base's body x axis
    ex = np.asarray(d.base_rotation)[:, 0]
    mirror = np.eye(3) - 2.0 * np.outer(ex, ex)
    np.testing.assert_allclose(seven.positions, three.positions @ mirror.T, atol=1e-7 * d.length)


@pytest.mark.parametrize("taper", [True, False])
def test_every_tentacle_configuration_solves_cold(taper):
    """All 22 configurations, nominal material, solved cold (the prediction page's premise)."""
    robot = _nominal(taper)
    for c in range(len(TENTACLE)):
        res = _cold(robot, c)
        assert res.residual <= 1e-8


def test_the_measurements_model_evaluates_the_tentacles_markers():
    """Sanity of the marker model on the real layout: predicting the markers of a fit with
    ``evaluate`` gives back the fit's RMS."""
    d = TENTACLE
    m = Measurements(length=d.length, s=d.marker_s, points=d.markers[:3],
                     offsets=d.marker_offsets, base_rotation=d.base_rotation)  # fmt: skip
    fit = cg.identify(m, K=3)
    where = Measurements(length=d.length, s=d.marker_s, offsets=d.marker_offsets)
    pred = evaluate(fit.coeffs, where, base_rotation=fit.base_rotation).points
    rms = np.sqrt(np.mean(np.sum((pred - d.markers[:3]) ** 2, axis=-1), axis=-1))
    np.testing.assert_allclose(rms, fit.rms, rtol=1e-9)
