"""``interrupts.shielded``: a signal that lands where a C library calls back into Python
(torch's import, for one) is held and raised when the section ends, not dropped."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from spectrl_dsl import interrupts

ROOT = Path(__file__).resolve().parents[1]

# qsort calls ``compare`` back from C; its first call sends the signal, so the handler runs
# inside a ctypes callback, where CPython prints an exception and drops it.
_CALLBACK = """
import ctypes, os, signal, sys
from spectrl_dsl import interrupts

installed, shield, signum = sys.argv[1] == "1", sys.argv[2] == "1", int(sys.argv[3])
if installed:
    interrupts.install()
calls = []

def compare(a, b):
    if not calls:
        os.kill(os.getpid(), signum)
    calls.append(1)
    return 0

values = (ctypes.c_int * 16)(*range(16))
compare_type = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)

def sort():
    ctypes.CDLL(None).qsort(values, 16, ctypes.sizeof(ctypes.c_int), compare_type(compare))

try:
    if shield:
        with interrupts.shielded():
            sort()
    else:
        sort()
except KeyboardInterrupt as err:
    print(type(err).__name__, len(calls))
    sys.exit(3)
print("ran on", len(calls))
"""


def _callback_run(installed, shield, signum=signal.SIGINT):
    env = dict(os.environ,
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-c", _CALLBACK, str(int(installed)), str(int(shield)),
                           str(int(signum))], capture_output=True, text=True, env=env, timeout=60)


@pytest.mark.parametrize("installed", [True, False])
def test_a_ctrl_c_in_a_ctypes_callback_is_dropped_without_the_shield(installed):
    """Why the section exists: the interrupt is printed, dropped, and the program runs on."""
    done = _callback_run(installed, shield=False)
    assert done.returncode == 0 and done.stdout.startswith("ran on"), done
    assert "Exception ignored on calling ctypes callback" in done.stderr


@pytest.mark.parametrize("installed, signum, raised", [
    (True, signal.SIGINT, "KeyboardInterrupt"), (True, signal.SIGTERM, "Terminated"),
    (False, signal.SIGINT, "KeyboardInterrupt")])
def test_the_shield_holds_the_signal_and_raises_it_when_the_section_ends(installed, signum,
                                                                          raised):
    done = _callback_run(installed, shield=True, signum=signum)
    assert done.returncode == 3, done
    name, calls = done.stdout.split()
    assert name == raised and int(calls) > 1   # the sort ran to its end first
    assert "Exception ignored" not in done.stderr


@pytest.fixture
def installed_handlers():
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    interrupts.install()
    interrupts.reset()
    yield
    interrupts.reset()
    interrupts._state["installed"] = False
    for s, handler in saved.items():
        signal.signal(s, handler)


def test_inside_a_deferred_section_the_signal_waits_for_that_section(installed_handlers):
    with interrupts.deferred():
        with interrupts.shielded():
            os.kill(os.getpid(), signal.SIGINT)
        assert interrupts.received() == signal.SIGINT   # recorded, not raised here
    with pytest.raises(KeyboardInterrupt):   # a signal before the section is not its to raise
        with interrupts.shielded():
            pass
        raise KeyboardInterrupt


def test_an_error_in_the_section_gives_way_to_the_interrupt(installed_handlers):
    with pytest.raises(KeyboardInterrupt) as caught:
        with interrupts.shielded():
            os.kill(os.getpid(), signal.SIGINT)
            raise ValueError("the section's own error")
    assert isinstance(caught.value.__context__, ValueError)


