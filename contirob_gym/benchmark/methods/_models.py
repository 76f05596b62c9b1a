"""The model-file helpers' former home, kept as an import path for the tests that check the
shipped (published) models by it (``tests/test_shipped_configs.py``,
``tests/test_sensing_contract.py``); the helpers live in :mod:`contirob_gym.learned.records`."""

from contirob_gym.learned.records import checked_sha256, file_sha256, record_path

__all__ = ["checked_sha256", "file_sha256", "record_path"]
