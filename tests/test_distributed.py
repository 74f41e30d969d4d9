"""Multi-process teacher training through ``jax.distributed`` with local CPU processes.

Every run is ``ghost-jax train teacher`` (``cli.train.run_train``) in a subprocess on the probe
env (``ghost_jax.testing.ProbeEnv``: no MJX), 16 envs x 4 steps, 2 epochs x 2 minibatches, one
PPO iteration per update. The multi-process runs are two processes with two host devices
each on a localhost coordinator, CPU collectives through gloo; the reference is one process
with four host devices, the same global batch and mesh size.
"""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp
import pytest

from ghost_jax.distributed import DistributedConfig, DistributedConfigError
from ghost_jax.runs import restore_newest_step

REPO_ROOT = Path(__file__).resolve().parents[1]
DRIVER = textwrap.dedent("""
    import sys
    import jax.numpy as jnp
    import tyro
    from ghost_jax.cli.train import TrainTeacher, run_train
    from ghost_jax.teacher import loop
    from ghost_jax.testing import ProbeEnv

    loop.build_env = lambda cfg, *args, **kwargs: ProbeEnv.create(jnp.array([0.5, -0.3]))
    sys.exit(run_train(tyro.cli(TrainTeacher, args=sys.argv[1:])))
""")
PROBE = ["--network", "mlp", "--num-envs", "16", "--rollout-steps", "4", "--num-epochs", "2",
         "--num-minibatches", "2", "--iterations-per-update", "1", "--hidden", "8",
         "--num-bins", "1", "--no-evaluate"]
STEPS = 16 * 4  # env steps per iteration
RTOL = 1e-5  # losses of the same SPMD program; gloo's all-reduce may sum in another order
HEARTBEAT_S = 5
KILL_BOUND_S = HEARTBEAT_S + 25  # the stated bound: heartbeat timeout + slack for a busy CPU
PROCESS_TIMEOUT_S = 300


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _start(args: list[str], devices: int, log: Path) -> subprocess.Popen:
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}"
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=flags.strip(),
               JAX_COMPILATION_CACHE_DIR=str(REPO_ROOT / ".pytest_cache" / "xla"))
    return subprocess.Popen([sys.executable, "-c", DRIVER, *args], cwd=REPO_ROOT, env=env,
                            stdout=log.open("w"), stderr=subprocess.STDOUT)


def _pair(out: Path, args: list[str], logs: Path, port: int) -> list[subprocess.Popen]:
    """Processes 0 and 1 of a two-process run, two host devices each."""
    dist = ["--coordinator", f"localhost:{port}", "--num-processes", "2", "--devices", "2",
            "--heartbeat-timeout", str(HEARTBEAT_S), "--join-timeout", "120"]
    return [_start(["--out", str(out), *PROBE, *args, *dist, "--process-id", str(k)], 2,
                   logs / f"p{k}.log") for k in (0, 1)]


def _finish(proc: subprocess.Popen, log: Path) -> str:
    try:
        proc.wait(timeout=PROCESS_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    text = log.read_text()
    assert proc.returncode == 0, text[-3000:]
    return text


def _losses(run_dir: Path) -> list[float]:
    with (run_dir / "metrics.csv").open(newline="") as f:
        return [float(r["ppo/loss"]) for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """A two-process run of 3 iterations and a one-process, four-device run of 4, started at
    once (the CPU is shared; the three processes compile side by side)."""
    root = tmp_path_factory.mktemp("dist")
    t0 = time.time()
    pair = _pair(root / "two", ["--steps", str(3 * STEPS), "--checkpoint-every", "3"], root,
                 _free_port())
    one = _start(["--out", str(root / "one"), *PROBE, "--steps", str(4 * STEPS),
                  "--devices", "4"], 4, root / "one.log")
    for k, p in enumerate(pair):
        _finish(p, root / f"p{k}.log")
    _finish(one, root / "one.log")
    print(f"two-process run and one-process reference: {time.time() - t0:.1f} s")
    return {"two": root / "two", "one": root / "one", "root": root}


def test_two_processes_match_one_process(runs):
    two, one = _losses(runs["two"]), _losses(runs["one"])
    assert len(two) == 3  # one row per update: only process 0 wrote metrics.csv
    np.testing.assert_allclose(two, one[:3], rtol=RTOL)
    assert len(list((runs["two"] / "tb").iterdir())) == 1  # one TensorBoard event file
    assert (runs["two"] / "config.json").is_file()
    assert "run directory" not in (runs["root"] / "p1.log").read_text()  # process 1 is quiet


def test_two_process_checkpoint_resumes_in_one_process(runs):
    """Saved by two processes (four devices), continued by one process on one device: the
    fourth update's loss is the uninterrupted four-device run's (the probe env's resets are
    deterministic, so a resume loses nothing)."""
    log = runs["root"] / "resume.log"
    text = _finish(_start(["--out", str(runs["two"]), *PROBE, "--steps", str(4 * STEPS),
                           "--resume"], 1, log), log)
    assert "resumed from iteration 3" in text
    np.testing.assert_allclose(_losses(runs["two"]), _losses(runs["one"]), rtol=RTOL)


@pytest.mark.parametrize("victim", [1, pytest.param(0, marks=pytest.mark.slow)])
def test_killed_process_ends_the_other(tmp_path, victim):
    """SIGKILL one process mid-run (after checkpoint 2; process 0 hosts the coordinator): the
    other exits non-zero within ``KILL_BOUND_S`` and the newest finished checkpoint is
    intact."""
    out = tmp_path / "run"
    procs = _pair(out, ["--steps", str(10_000 * STEPS), "--checkpoint-every", "2"], tmp_path,
                   _free_port())
    try:
        deadline = time.time() + PROCESS_TIMEOUT_S
        while not (out / "checkpoints" / "2").is_dir():  # renamed there once finished
            assert all(p.poll() is None for p in procs), (tmp_path / "p0.log").read_text()
            assert time.time() < deadline, "no checkpoint saved"
            time.sleep(0.2)
        procs[victim].send_signal(signal.SIGKILL)
        killed = time.time()
        survivor = procs[1 - victim]
        survivor.wait(timeout=KILL_BOUND_S)
        took = time.time() - killed
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    text = (tmp_path / f"p{1 - victim}.log").read_text()
    assert survivor.returncode != 0 and took < KILL_BOUND_S, text[-3000:]
    print(f"process {1 - victim} exited {took:.1f} s after process {victim} was killed")
    # the coordinator's heartbeat check, gloo's collective losing its peer, or (the
    # coordinator gone) JAX's error poll
    assert any(m in text for m in (f"Task {victim} heartbeat timeout", "closed by peer",
                                   "reset by peer", "Read error",
                                   "distributed service detected fatal errors")), text[-3000:]
    with ocp.CheckpointManager(out / "checkpoints") as mgr:  # lists finished saves only
        step = mgr.latest_step()
    assert step is not None and step >= 2
    meta = ocp.StandardCheckpointer().metadata(out / "checkpoints" / str(step) / "default")
    tree = jax.tree.map(lambda m: jax.ShapeDtypeStruct(m.shape, m.dtype),
                        dict(meta.item_metadata))
    restored = restore_newest_step(out / "checkpoints", tree, numpy=True)
    assert restored is not None and restored[0] == step
    assert int(restored[1]["iteration"]) == step
    params = jax.tree.leaves(restored[1]["ppo"]["params"])
    assert params and all(np.isfinite(x).all() for x in params)


def test_a_process_that_never_joins_ends_the_other(tmp_path):
    """Process 0 alone, its peer never started: ``initialize`` fails after the join timeout
    with a clear error (the CLI calls it before anything else)."""
    script = textwrap.dedent(f"""
        from ghost_jax.distributed import DistributedConfig, initialize
        initialize(DistributedConfig(coordinator="localhost:{_free_port()}", num_processes=2,
                                     process_id=0, init_timeout_s=3))
    """)
    t0 = time.time()
    res = subprocess.run([sys.executable, "-c", script], cwd=REPO_ROOT, capture_output=True,
                         text=True, timeout=120, env=dict(os.environ, JAX_PLATFORMS="cpu"))
    took = time.time() - t0
    assert res.returncode != 0, res.stderr[-2000:]
    assert "DEADLINE_EXCEEDED" in res.stderr or "timed out" in res.stderr, res.stderr[-2000:]
    print(f"never-joined peer: exit after {took:.1f} s (join timeout 3 s)")


def test_config_reads_flags_then_environment():
    env = {"JAX_NUM_PROCESSES": "4", "JAX_PROCESS_ID": "3"}
    cfg = DistributedConfig(coordinator="node0:1234").resolve(env)
    assert (cfg.num_processes, cfg.process_id, cfg.active) == (4, 3, True)
    flags = DistributedConfig(num_processes=2, process_id=1).resolve(env)
    assert (flags.num_processes, flags.process_id) == (2, 1)
    assert not DistributedConfig().resolve({}).active  # one process: nothing to join
    assert DistributedConfig().resolve({"JAX_COORDINATOR_ADDRESS": "h:1"}).active
    assert DistributedConfig(enabled=True).resolve({}).active  # SLURM etc.: jax detects


@pytest.mark.parametrize("cfg, env, message", [
    (DistributedConfig(coordinator="node0"), {}, "not HOST:PORT"),
    (DistributedConfig(num_processes=2, process_id=2), {}, "--process-id 2"),
    (DistributedConfig(num_processes=0), {}, "--num-processes 0"),
    (DistributedConfig(), {"JAX_PROCESS_ID": "one"}, "JAX_PROCESS_ID='one'"),
    (DistributedConfig(heartbeat_timeout_s=0), {}, "timeouts"),
])
def test_bad_settings_are_refused(cfg, env, message):
    with pytest.raises(DistributedConfigError, match=message):
        cfg.resolve(env)


def test_bad_flags_end_in_one_line_before_anything_is_written(tmp_path, capsys):
    from ghost_jax.cli.main import main

    out = tmp_path / "run"
    assert main(["train", "teacher", "--out", str(out), "--network", "mlp", "--num-processes",
                 "2", "--process-id", "5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "--process-id 5" in err and err.count("\n") == 1
    assert not out.exists()


def test_sweeps_refuse_multi_process(tmp_path, capsys):
    from ghost_jax.cli.main import main

    assert main(["train", "sweep", "--out", str(tmp_path / "s"), "--network", "mlp", "--grid",
                 "ppo.lr=[1e-3]", "--coordinator", "localhost:1234"]) == 2
    assert "multi-process (--coordinator etc.): not for sweeps" in capsys.readouterr().err
