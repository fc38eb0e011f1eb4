"""Issue #14, concurrent writers: a run holds an exclusive OS lock on its out_dir; a second writer
is refused at once, naming the directory (the CLI in one line); two processes released at the
same instant, many times, never mix a dataset and never die of FileNotFoundError."""

import json
import multiprocessing as mp
import queue
import subprocess
import sys
import threading
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

import skycov
from skycov import coverage
from skycov.cli import main
from skycov.coverage import dataset
from tables import same_table

N, CHUNK, ROUNDS = 120, 30, 20


HOLD = ("import sys, time; from pathlib import Path; from skycov.coverage import dataset; "
        "lock = dataset.DirectoryLock(Path(sys.argv[1]), 'out_dir'); print('held', flush=True); time.sleep(120)")


TRY = ("import sys; from pathlib import Path; from skycov.coverage import dataset; "
       "dataset.DirectoryLock(Path(sys.argv[1]), 'out_dir')")


def test_a_second_writer_is_refused_at_once_naming_the_directory(harmoni, tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match=rf"invalid out_dir = '{out}': another skycov run \(process "
                                             rf"{holder.pid}\) is writing into this directory now"):
            coverage.run_coverage(harmoni, n_fields=10, out_dir=out)
        assert time.perf_counter() - t0 < 1.0  # at once, not after waiting
        assert main(["coverage", "--fields", "10", "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(
            f"skycov coverage: error: invalid --out = '{out}': another skycov run (process {holder.pid})")
        assert not (out / dataset.MARKER).exists()
    finally:
        holder.kill()
        holder.wait()
    # another thread of this process is refused too; the holding thread may re-enter
    with dataset.DirectoryLock(out, "out_dir"):
        with dataset.DirectoryLock(out, "out_dir"):
            pass
        errors = []

        def other():
            try:
                dataset.DirectoryLock(out, "out_dir")
            except ValueError as exc:
                errors.append(str(exc))

        t = threading.Thread(target=other)
        t.start()
        t.join()
        assert errors and "another skycov run (another thread of this process)" in errors[0]

    # released on an exception inside the run, and on return
    def boom(*args):
        raise RuntimeError("interrupted")

    monkeypatch.setattr(coverage.run, "_run_chunks", boom)
    with pytest.raises(RuntimeError, match="interrupted"):
        coverage.run_coverage(harmoni, n_fields=10, chunk_size=5, out_dir=out)
    monkeypatch.undo()
    r = coverage.run_coverage(harmoni, n_fields=10, chunk_size=5, out_dir=out)
    assert r.fields.num_rows == 10
    with dataset.DirectoryLock(out, "out_dir"):
        pass


def test_the_cli_holds_the_lock_across_the_preparation(harmoni, tmp_path, monkeypatch, capsys):
    """`skycov coverage --out DIR` takes the lock before the seconds-long preparation: a writer
    starting meanwhile is refused then, not after its own preparation."""
    out = tmp_path / "cli"
    seen = []
    real = skycov.System.prepared

    def prepared(self):
        if not seen:
            seen.append(subprocess.run([sys.executable, "-c", TRY, str(out)], capture_output=True, text=True,
                                       timeout=60).stderr)
        return real(harmoni)

    monkeypatch.setattr(skycov.System, "prepared", prepared)
    assert main(["coverage", "--fields", "20", "--chunk", "10", "--out", str(out), "--no-progress"]) == 0
    monkeypatch.setattr(skycov.System, "prepared", real)
    assert seen and f"invalid out_dir = '{out}': another skycov run (process " in seen[0]
    assert len(list((out / "fields").glob("part-*.parquet"))) == 2


def _cheap_system():
    """A cheap system for the writers: the test exercises the lock, the marker and the parts, not
    the physics; the analytic noise model spares each process the physical response's frames
    (≈ 15 CPU-s over the 0–30″ nodes, docs/performance.md), which no assertion reads."""
    import skycov

    return skycov.System.harmoni_ltao(
        loop=skycov.LoopConfig(controller="integrator", n_noise=8),
        lowfs=skycov.LowOrderWFS(frame_rates_hz=(100.0, 400.0), noise_model="analytic"), field_radius_arcsec=30.0)


def _writer(barrier, tasks, results):
    """A process that prepares a system once, then for each task waits at the barrier with the
    other writer and runs into the task's directory."""
    system = _cheap_system()
    system.prepared()
    results.put(("ready",))
    while (task := tasks.get()) is not None:
        rnd, out, seed = task
        barrier.wait()
        try:
            coverage.run_coverage(system, n_fields=N, seed=seed, chunk_size=CHUNK, out_dir=out)
            results.put((rnd, seed, "ok", ""))
        except ValueError as exc:
            results.put((rnd, seed, "refused", str(exc)))
        except BaseException as exc:  # noqa: BLE001 — what the test must never see
            results.put((rnd, seed, "crash", f"{type(exc).__name__}: {exc}"))


def _dataset(out):
    parts = sorted((out / "fields").glob("part-*.parquet"))
    hashes = {pq.read_schema(p).metadata[dataset.HASH_KEY] for p in parts}
    seeds = {pq.read_schema(p).metadata[b"seed"] for p in parts}
    table = pq.read_table(out / "fields").replace_schema_metadata(None)
    return len(parts), hashes, seeds, table


def test_two_writers_released_at_the_same_instant_never_mix_a_dataset(tmp_path):
    """ROUNDS rounds, two processes released by a barrier into one new directory: with the same
    seed both succeed (one after the other, the second resuming) or one is refused for the
    lock; with different seeds exactly one succeeds. Always: no crash (no FileNotFoundError),
    the marker and every part hold the winner's configuration, the fields equal the winner's."""
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(2)
    results = ctx.Queue()
    tasks = [ctx.Queue(), ctx.Queue()]
    procs = [ctx.Process(target=_writer, args=(barrier, tasks[i], results), daemon=True) for i in range(2)]
    for p in procs:
        p.start()
    try:
        for _ in range(2):
            assert results.get(timeout=300) == ("ready",)
        reference = {}
        outcomes = {"sequential": 0, "locked": 0, "marker": 0}
        for rnd in range(ROUNDS):
            out = tmp_path / f"round{rnd}"
            seeds = (1, 1) if rnd % 2 == 0 else (1, 2)
            for i in range(2):
                tasks[i].put((rnd, str(out), seeds[i]))
            got = [results.get(timeout=120) for _ in range(2)]
            crashes = [g for g in got if g[2] == "crash"]
            assert not crashes, crashes
            ok = [g for g in got if g[2] == "ok"]
            refused = [g for g in got if g[2] == "refused"]
            for g in refused:
                assert f"invalid out_dir = '{out}'" in g[3], g
                if "another skycov run" in g[3]:
                    outcomes["locked"] += 1
                else:
                    assert "another configuration" in g[3], g
                    outcomes["marker"] += 1
            if seeds[0] != seeds[1]:
                assert len(ok) == 1, got
            else:
                assert len(ok) >= 1, got
                outcomes["sequential"] += len(ok) == 2
            winner = ok[0][1]
            n_parts, hashes, part_seeds, table = _dataset(out)
            marker = json.loads((out / dataset.MARKER).read_text())
            assert n_parts == N // CHUNK and len(hashes) == 1 and part_seeds == {str(winner).encode()}
            assert marker["seed"] == winner and hashes == {dataset.config_hash(marker).encode()}
            assert np.array_equal(table["field_id"].to_numpy(), np.arange(N))
            if winner in reference:
                assert same_table(table, reference[winner])
            reference[winner] = table
            assert not list(out.glob("**/.*.tmp")), "a temporary file left behind"
        assert outcomes["locked"] + outcomes["marker"] >= ROUNDS // 2  # every different-seed round refused one
    finally:
        for t in tasks:
            t.put(None)
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.kill()
        try:
            while True:
                results.get_nowait()
        except queue.Empty:
            pass
