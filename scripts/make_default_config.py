"""Print configs/default.toml, generated from the settings dataclasses.

    python scripts/make_default_config.py > configs/default.toml

tests/analysis/test_config.py checks that the file equals this output.
"""

from granpiv.analysis.settings import default_toml

if __name__ == "__main__":
    print(default_toml(), end="")
