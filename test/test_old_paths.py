"""The module paths before twomr_control's rooms import for one release, with a warning.

``twomr_control.law`` and the other old paths (``twomr_control.MOVED``) are the same
module objects as their new homes, so a user's ``isinstance`` checks and monkeypatches
keep working; each import of an old path warns with the new one.
"""

import importlib
import subprocess
import sys
import warnings

import pytest

import twomr_control
from twomr_control import MOVED


@pytest.mark.parametrize("old", sorted(MOVED))
def test_an_old_path_is_the_new_module_and_says_where_it_went(old):
    sys.modules.pop(f"twomr_control.{old}", None)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        module = importlib.import_module(f"twomr_control.{old}")
    assert module is importlib.import_module(f"twomr_control.{MOVED[old]}")
    assert any(issubclass(w.category, DeprecationWarning)
               and f"twomr_control.{MOVED[old]}" in str(w.message) for w in seen), seen


def test_the_old_from_import_styles_work_in_a_fresh_interpreter():
    code = ("import warnings; warnings.simplefilter('error', DeprecationWarning)\n"
            "try:\n    from twomr_control.law import sliding_variable\n"
            "except DeprecationWarning as w:\n    print('warned:', w)\n"
            "warnings.simplefilter('ignore')\n"
            "from twomr_control import law, params\n"
            "from twomr_control.laws import law as new\n"
            "from twomr_control.parameters import table\n"
            "assert law is new and params is table\n"
            "from twomr_control.sliding_mode import SlidingModeController as S\n"
            "print('ok', S.__module__)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "warned: twomr_control.law is now twomr_control.laws.law" in r.stdout
    assert "ok twomr_control.laws.sliding_mode" in r.stdout


def test_a_name_that_never_was_a_module_is_still_an_error():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("twomr_control.no_such_module")
    with pytest.raises(AttributeError):
        twomr_control.no_such_module  # noqa: B018
