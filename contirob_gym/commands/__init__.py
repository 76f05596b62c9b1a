"""The parsers of the ``contirob`` sub-commands whose working modules are slow to import.

A module here imports only the standard library and :mod:`contirob_gym._cli_text` /
:mod:`contirob_gym._config_io`, so the dispatcher (:mod:`contirob_gym.cli`) parses a command line
with it before importing the work: ``--help`` and a mistyped option answer at once, without
numba, scipy, torch or the method registry. The working module builds its parser from the same
function, so there is one definition of every option.
"""
