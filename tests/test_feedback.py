"""Honest feedback (ftcarm.feedback and its users): one compile line per command with a
measured estimate, progress that counts the loop and not its compilation and reports to
the end, refusals that name the real sizes, and Ctrl-C at any moment of the start-up."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

from ftcarm import cli, codegen, feedback
from ftcarm.analysis.compare import comparison_scenario
from ftcarm.codegen import compile_times, integrators
from ftcarm.config.scenario import load_scenario
from ftcarm.errors import ConfigError
from ftcarm.interrupt import is_interrupt
from ftcarm.sim import ahead, simulator
from tests.conftest import short_scenario, short_scenario_file


def dh_default() -> str:
    """The estimate said for one 4-joint DH module before any was measured here."""
    return compile_times._about(compile_times.DEFAULT_COMPILE_SECONDS["dh"][1])


class FakeClock:
    """A monotonic clock that moves only when told to."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def fake_clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    clock = FakeClock()
    monkeypatch.setattr(feedback, "time", types.SimpleNamespace(monotonic=clock))
    return clock


@pytest.fixture
def fresh_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty kernel cache, and no module loaded or said to compile yet in this process."""
    monkeypatch.setenv("FTCARM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(codegen.load, "_MODULES", {})
    monkeypatch.setattr(compile_times, "_ANNOUNCED", set())
    return tmp_path / "cache"


def test_progress_counts_only_the_time_it_runs(fake_clock, monkeypatch, capsys) -> None:
    monkeypatch.setattr(feedback, "LINE_EVERY", 10.0)
    with feedback.Progress(100, "work", unit="run", started=False) as p:
        fake_clock.now += 500  # set-up (compiling) before the work starts
        p.start()
        fake_clock.now += 12
        p.set(40)
        p.pause()
        fake_clock.now += 300  # the next group's compile
        p.start()
        fake_clock.now += 3
        p.set(60)  # 3 s since the last line: none
        p.set(100)
    assert capsys.readouterr().err.splitlines() == [
        "ftcarm: work: 40% (40 of 100 runs, 12 s)",
        "ftcarm: work: 100% (100 of 100 runs, 15 s)",  # the last line, at the end
    ]


class _CompilingKernel:
    """A stand-in for a module's ``run_chunk``: "compiles" for 100 s of the fake clock
    (no signature meanwhile, as a Numba dispatcher), then runs its samples at 11 s per 64."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.signatures: list[str] = []

    def __call__(self, plant, ctrl, sim, ref, out, stop, done, b0, nl) -> None:
        self.clock.now += 100.0
        time.sleep(0.15)  # the waiting thread sees it compiling
        self.signatures.append("compiled")
        n_samples = int(sim.n_samples[b0])
        for k in range(0, n_samples, integrators.PROGRESS_EVERY):
            done[b0] = k
            time.sleep(0.06)  # one look of the waiting thread (every 0.05 s) per block
            self.clock.now += 11.0
        out.status[b0] = integrators.OK
        done[b0] = n_samples


def test_run_progress_starts_with_the_loop_and_reports_to_the_end(
    paper, fake_clock, fresh_cache, monkeypatch, capsys
) -> None:
    """The plain progress lines of a run that compiles first: the seconds they show are
    the loop's alone, they go on while it runs and the last one says it is done; the
    compile time is kept for the next estimate."""
    kernel = _CompilingKernel(fake_clock)
    module = type(sys)("fake_kernels")
    module.run_chunk = kernel
    monkeypatch.setattr(codegen, "kernels", lambda parts: module)
    sc = short_scenario(paper, duration=3.0)  # 301 samples: 5 blocks of 64
    simulator.simulate(sc, "smc", progress=True)
    err = capsys.readouterr().err.splitlines()
    lines = [line for line in err if " samples, " in line]
    assert len(lines) >= 3, err
    seconds = [int(line.rsplit(", ", 1)[1].split()[0]) for line in lines]
    assert max(seconds) < 100  # the 100 s of compiling are not the run's
    assert seconds == sorted(seconds)
    assert lines[-1].endswith(": 100% (301 of 301 samples, 55 s)")
    assert [line for line in err if "compiling" in line] == [
        f"ftcarm: compiling the kernels of smc for the 4-joint arm paper (about {dh_default()} s, "
        f"once; cached in {fresh_cache / 'kernels'})"
    ]
    (kind, recorded), = compile_times._stored_times().items()  # fmt: skip
    assert kind == "dh/4" and len(recorded) == 1 and 0.1 < recorded[0] < 30  # slept 0.15 s


def test_compiling_is_said_once_per_command_with_a_measured_estimate(
    fresh_cache, capsys, monkeypatch
) -> None:
    sc = comparison_scenario("paper", ["smc", "smc_rbf", "pd_g"])
    with feedback.command():
        assert simulator.announce_kernels(sc, ["smc", "smc_rbf", "pd_g"], processes=2)
        assert not simulator.announce_kernels(sc, ["smc"])  # said already
        groups = simulator.kernel_groups(sc, ["pd_g"], lanes=32)
        assert compile_times.announce_compile(list(groups.items()), "paper")  # another module...
    assert capsys.readouterr().err == (  # ...but one line per command; two modules at once
        "ftcarm: compiling the kernels of smc, smc_rbf, pd_g for the 4-joint arm paper "
        f"(about {dh_default()} s, in 2 processes, once; cached in {fresh_cache / 'kernels'})\n"
    )
    # Measured here: the estimate is this machine's median, said to be so.
    parts = next(iter(simulator.kernel_groups(sc, ["smc"], lanes=32)))
    for seconds in (30.0, 20.0, 1000.0):
        compile_times.record_compile(parts, seconds)
    assert compile_times.compile_seconds(parts) == (30.0, True)
    monkeypatch.setattr(compile_times, "_ANNOUNCED", set())
    assert simulator.announce_kernels(sc, ["smc"], lanes=32)
    assert "(about 30 s on this machine, once;" in capsys.readouterr().err
    # Compiled (in Numba's cache): nothing to say.
    monkeypatch.setattr(compile_times, "_ANNOUNCED", set())
    monkeypatch.setattr(compile_times, "is_compiled", lambda parts: True)
    assert not simulator.announce_kernels(sc, ["smc", "pd_g"])
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("setting", "value", "expected"),
    [
        ("FTCARM_MAX_RUN_SECONDS", "0.001",
         "(smc_rbf: 3001 samples x 10 plant steps each, 4 joints, 100 neurons)"),
        ("FTCARM_MAX_MEMORY", "1M", "(smc_rbf: 3001 samples x 4 joints, 100 neurons)"),
    ],
)  # fmt: skip
def test_a_refused_run_names_its_real_sizes(monkeypatch, setting, value, expected) -> None:
    monkeypatch.setenv(setting, value)
    with pytest.raises(ConfigError) as info:
        load_scenario("paper")
    assert info.value.key == "simulation.sample_time"
    assert expected in info.value.message and setting in info.value.message


def test_import_is_light_and_the_names_are_there() -> None:
    code = (
        "import sys, ftcarm\n"
        "light = not {'numpy', 'numba', 'ftcarm.sim.simulator'} & set(sys.modules)\n"
        "from ftcarm import load_scenario, simulate\n"
        "print(light, ftcarm.simulate is simulate, callable(ftcarm.SimResult.rmse))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout  # fmt: skip
    assert out.split() == ["True", "True", "True"]


def test_a_ctrl_c_wrapped_by_a_class_creation_is_an_interrupt(monkeypatch) -> None:
    """Python 3.11 wraps a KeyboardInterrupt raised in ``__set_name__`` (a class being
    created while a module is imported: seen in Numba's llvm_pass_timings at start-up) in
    a RuntimeError; the command still ends as an interrupt, 130, not a traceback."""

    class Descriptor:
        def __set_name__(self, owner: type, name: str) -> None:
            raise KeyboardInterrupt

    def command(argv):  # a command whose import is interrupted so
        type("Created", (), {"attr": Descriptor()})

    with pytest.raises(RuntimeError) as caught:
        command([])
    assert is_interrupt(caught.value) and not is_interrupt(RuntimeError("other"))
    monkeypatch.setattr(cli, "_main", command)
    assert cli.main([]) == cli.EXIT_INTERRUPTED
    monkeypatch.setattr(cli, "_main", lambda argv: (_ for _ in ()).throw(RuntimeError("x")))
    with pytest.raises(RuntimeError, match="x"):
        cli.main([])


def _default_sigint() -> None:
    """In the child before it runs Python: SIGINT's default action, unblocked."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_ctrl_c_at_any_moment_of_the_start_up(tmp_path: Path) -> None:
    """SIGINT to a real `python -m ftcarm run` while it starts (importing NumPy and Numba,
    reading the scenario, compiling or running), at delays counted from the moment the
    interpreter is up (the environment's own start-up, ``site`` and its ``.pth`` files,
    comes before any ftcarm code): one line, exit status 130, no traceback."""
    # long: 3000 s at 100 plant steps per sample, about 12 s of loop on a warm cache (at 10
    # steps the warm run could end before the last, 2 s, interrupt: exit 0, seen once)
    path = short_scenario_file(
        tmp_path, {"duration = 30.0": "duration = 3000.0", "substeps = 10 ": "substeps = 100 "}
    )
    for delay in (0.1, 0.3, 0.5, 1.0, 2.0):
        argv = ["ftcarm", "run", str(path), "--no-figures", "--out", str(tmp_path / str(delay))]
        code = (
            "import runpy, signal, sys; print('up', signal.getsignal(signal.SIGINT), "
            "sorted(signal.pthread_sigmask(signal.SIG_BLOCK, [])), file=sys.stderr, flush=True); "
            f"sys.argv = {argv!r}; runpy.run_module('ftcarm', run_name='__main__')"
        )
        # as from a terminal: SIGINT neither ignored nor blocked, whatever an earlier test of
        # this worker left (both are inherited across fork and exec)
        proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True,
                                preexec_fn=_default_sigint)  # fmt: skip
        assert proc.stderr is not None
        up = proc.stderr.readline()
        assert up.startswith("up <built-in function default_int_handler> []"), up
        time.sleep(delay)
        assert proc.poll() is None, f"ended before {delay} s"
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # the Ctrl-C was lost: say where it was, end it
            proc.kill()
            _, err = proc.communicate()
            pytest.fail(f"SIGINT at {delay} s was lost ({up.strip()}); stderr:\n{err}")
        assert (proc.returncode, err.splitlines()[-1:]) == (130, ["ftcarm: interrupted"]), err
        assert "Traceback" not in err and "Exception ignored" not in err, err


def test_the_helper_starts_deaf_to_ctrl_c() -> None:
    """The compile-ahead helper shares the terminal's Ctrl-C: it starts with SIGINT
    blocked, so it cannot die with a traceback while it starts; the caller stops it."""
    proc = multiprocessing.get_context("spawn").Process(target=time.sleep, args=(30,))
    ahead._start_without_sigint(proc)
    try:
        assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # ours: back
        for _ in range(5):  # while it starts, and after
            os.kill(proc.pid, signal.SIGINT)
            time.sleep(0.1)
        assert proc.is_alive()
    finally:
        proc.terminate()
        proc.join(5)
    assert proc.exitcode == -signal.SIGTERM


def test_ctrl_c_while_numba_compiles_lands_after_the_compile() -> None:
    """Raised inside Numba's compiler (a first run compiles the reference's and the
    diagnosis' functions in the main thread) a KeyboardInterrupt is lost in a C callback
    or leaves a half-compiled function: the command's handler holds it back while this
    thread holds Numba's compiler lock and raises it as soon as the compile is done."""
    from numba.core.compiler_lock import global_compiler_lock

    from ftcarm.interrupt import Sigint

    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    t0 = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt), Sigint():
            with global_compiler_lock:  # compiling, in this thread
                signal.raise_signal(signal.SIGINT)
                time.sleep(0.3)  # resent meanwhile: held back
                compiled = time.monotonic()
            time.sleep(5.0)  # raised here, at once
    finally:
        signal.signal(signal.SIGINT, before)
    assert compiled - t0 >= 0.3 and time.monotonic() - compiled < 0.5
    assert signal.getsignal(signal.SIGINT) is before


def test_ctrl_c_lost_in_a_callback_is_sent_again() -> None:
    """A KeyboardInterrupt raised inside a callback Python cannot raise from (here a
    weakref callback, also ``__del__`` and ctypes callbacks) is "Exception ignored" and
    the command would run on: the command's handler sends it again, from outside."""
    import weakref

    from ftcarm.interrupt import Sigint

    class Thing:
        pass

    def lost(ref: object) -> None:
        raise KeyboardInterrupt  # as if Ctrl-C had come during the callback

    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), Sigint():
            thing = Thing()
            ref = weakref.ref(thing, lost)
            del thing  # the callback runs, and its KeyboardInterrupt is lost...
            t0 = time.monotonic()
            time.sleep(5.0)  # ...and comes again here
    finally:
        signal.signal(signal.SIGINT, before)
    assert ref() is None and time.monotonic() - t0 < 1.0


def test_a_ctrl_c_that_code_swallows_comes_again() -> None:
    """A KeyboardInterrupt that some code catches and ignores (once seen in the fresh-clone
    suite: the run went on to its end) is raised again, ``Sigint.AGAIN_S`` later, while the
    command still runs."""
    from ftcarm.interrupt import Sigint

    caught = 0
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), Sigint():
            t0 = time.monotonic()
            while time.monotonic() - t0 < 10.0:
                try:
                    if caught == 0 and time.monotonic() - t0 < 0.01:
                        os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(0.01)
                except KeyboardInterrupt:  # swallowed the first time, as a library might
                    caught += 1
                    t1 = time.monotonic()
                    if caught > 1:
                        raise
    finally:
        signal.signal(signal.SIGINT, before)
    assert caught == 2 and Sigint.AGAIN_S - 0.1 < t1 - t0 < Sigint.AGAIN_S + 1.0
