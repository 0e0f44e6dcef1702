"""Results that prove their integrity, the results folder's lock, size limits, whitelisted filters
and expressions, and the messages of config mistakes (docs/results.md).

Each class of fault is tested with generated cases: every kind of damage on every kind of chunk
file (rows, maps, best designs), random filters against pandas' own query as the reference, and
random hostile expressions, each rejected before anything is evaluated.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from uavland_jax import expressions
from uavland_jax.sweep import ConfigError, Programs, load, load_summary, parse, run, storage
from uavland_jax.sweep.storage import ResultsError

ROOT = Path(__file__).resolve().parent.parent

# rows, a map and best designs: the three kinds of chunk file; 3 chunks of 4 designs, one case
SMALL = {
    "name": "integrity", "seed": 5, "controllers": ["model_free"],
    "sampling": {"n": 4}, "run": {"chunk_size": 4, "compression": "none"},
    "plant": {"l": {"linspace": [0.02, 0.12, 3]}, "m": {"uniform": [0.3, 0.6]}},
    "summary": {"maps": [{"name": "region", "axes": ["l"], "values": ["alpha"]}],
                "best": {"by": "alpha", "k": 2}},
}
FOLDERS = ("chunks", "summary", "best")
# the compiled programs of SMALL, kept across this module's runs and resumes (`runner.Programs`):
# every test here runs the same sweep, which needs compiling once
PROGRAMS = Programs()


def quiet(_line: str) -> None:
    pass


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "res"
    run(parse(SMALL), out, log=quiet, tty=False, programs=PROGRAMS)
    return out


@pytest.fixture(scope="module")
def ref_frames(reference):
    s = load_summary(reference)
    return load(reference), s.maps["region"], s.best


def copy(reference, tmp_path, name="res") -> Path:
    out = tmp_path / name
    shutil.copytree(reference, out)
    return out


# --- 1. integrity -------------------------------------------------------------------------------

def test_manifest_records_every_file(reference):
    m = json.loads((reference / storage.MANIFEST).read_text())
    assert m["format"] == 2 and m["complete"]
    assert sorted(m["files"]) == [f"{d}/part-{c:06d}.parquet" for d in sorted(FOLDERS) for c in range(3)]
    for key, rec in m["files"].items():
        path = reference / key
        # independent of the writer: the file's bytes hashed here, its row count from parquet
        import hashlib

        assert rec["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert rec["bytes"] == path.stat().st_size and rec["rows"] == pq.read_metadata(path).num_rows
        assert (rec["chunk"], rec["first"], rec["designs"]) == (int(key[-14:-8]), 4 * int(key[-14:-8]), 4)
    assert storage.verify(reference)[0] == []


def _flip(path: Path, rng) -> None:
    """Flip one bit inside a data page (the first half of the file: after the magic, before the footer)."""
    b = bytearray(path.read_bytes())
    md = pq.read_metadata(path)
    col = md.row_group(0).column(int(rng.integers(md.num_columns)))
    start = col.data_page_offset
    b[int(rng.integers(start + 8, start + col.total_compressed_size))] ^= 1 << int(rng.integers(8))
    path.write_bytes(bytes(b))


DAMAGES = ("copy_beyond", "copy_over", "truncate", "empty", "flip", "garbage")


def _damage(out: Path, folder: str, kind: str, rng) -> Path:
    target = out / folder / "part-000001.parquet"
    if kind == "copy_beyond":  # a copy of chunk 0 saved under a number the plan does not have
        target = out / folder / "part-000100.parquet"
        shutil.copyfile(out / folder / "part-000000.parquet", target)
    elif kind == "copy_over":  # chunk 1 overwritten by chunk 2's file
        shutil.copyfile(out / folder / "part-000002.parquet", target)
    elif kind == "truncate":
        data = target.read_bytes()
        target.write_bytes(data[: int(rng.integers(1, len(data) - 1))])
    elif kind == "empty":
        target.write_bytes(b"")
    elif kind == "flip":
        _flip(target, rng)
    else:
        target.write_bytes(bytes(rng.integers(0, 256, 3000, dtype=np.uint8)))
    return target


@pytest.mark.parametrize("folder", FOLDERS)
def test_damaged_files_are_refused_by_name_and_resume_repairs_them(reference, ref_frames, tmp_path, folder):
    """Every kind of damage on every kind of chunk file: load refuses it naming the file (a bit
    flip in a page by the page checksums; one in a page header may pass, with the values unchanged),
    verify (sha256) lists it, resume moves it to damaged/ and
    recomputes exactly that chunk; the repaired folder equals the reference bit for bit."""
    rng = np.random.default_rng(abs(hash(folder)) % 1000)
    rows, maps, best = ref_frames
    config = parse(SMALL)
    for kind in DAMAGES:
        out = copy(reference, tmp_path, f"{folder}-{kind}")
        bad = _damage(out, folder, kind, rng)
        try:
            got = load(out) if folder == "chunks" else load_summary(out)
        except ResultsError as err:
            assert str(bad) in str(err), (kind, err)
        else:
            # only a flip in a page header (outside the page checksums) may get past load, and then
            # the values read are the reference's: nothing changed silently
            assert kind == "flip", kind
            if folder == "chunks":
                pd.testing.assert_frame_equal(got, rows, check_exact=True)
            else:
                pd.testing.assert_frame_equal(got.maps["region"], maps, check_exact=True)
                pd.testing.assert_frame_equal(got.best, best, check_exact=True)
        problems, _ = storage.verify(out)
        assert len(problems) == 1 and problems[0].startswith(str(bad)), (kind, problems)
        untouched = {p: p.stat().st_mtime_ns for d in FOLDERS for p in (out / d).iterdir() if p != bad}
        lines = []
        run(config, out, resume=True, log=lines.append, tty=False, programs=PROGRAMS)
        moved = list((out / storage.DAMAGED / folder).iterdir())
        assert len(moved) == 1 and moved[0].name.startswith(bad.name), (kind, moved)
        assert any(str(bad) in line and "moved to" in line for line in lines)
        # only the damaged chunk was recomputed (the other folders' files of chunk 1 are rewritten too)
        assert all(p.stat().st_mtime_ns == t for p, t in untouched.items() if not p.name.endswith("01.parquet"))
        assert storage.verify(out)[0] == []
        s = load_summary(out, verify=True)
        pd.testing.assert_frame_equal(load(out, verify=True), rows, check_exact=True)
        pd.testing.assert_frame_equal(s.maps["region"], maps, check_exact=True)
        pd.testing.assert_frame_equal(s.best, best, check_exact=True)


def test_verify_catches_a_changed_byte_that_the_pages_do_not_cover(reference, tmp_path):
    """A byte of the footer's statistics is outside every page checksum: load reads on, verify's
    sha256 names the file."""
    out = copy(reference, tmp_path)
    path = out / "chunks" / "part-000002.parquet"
    md = pq.read_metadata(path)
    b = bytearray(path.read_bytes())
    footer_start = len(b) - 8 - md.serialized_size
    b[footer_start + md.serialized_size // 2] ^= 0x01
    path.write_bytes(bytes(b))
    try:
        load(out)
    except ResultsError as err:  # some footer bytes are checked by load too (sizes, records)
        assert str(path) in str(err)
    with pytest.raises(ResultsError, match=str(path).replace(".", r"\.")):
        load(out, verify=True)


def test_format_1_folders_still_load_and_resume(reference, ref_frames, tmp_path):
    """A folder written before the records existed: no `files`, no footer records. load checks the
    row count and the design range, verify says what it cannot check, resume recomputes a chunk
    whose designs are wrong."""
    out = copy(reference, tmp_path)
    m = json.loads((out / storage.MANIFEST).read_text())
    del m["files"]
    m["format"] = 1
    (out / storage.MANIFEST).write_text(json.dumps(m))
    for d in FOLDERS:
        for p in (out / d).iterdir():
            t = pq.read_table(p)
            pq.write_table(t.replace_schema_metadata({}), p, compression="none")
    rows = ref_frames[0]
    pd.testing.assert_frame_equal(load(out), rows, check_exact=True)
    problems, notes = storage.verify(out)
    assert problems == [] and any("format 1" in n and "no checksums" in n for n in notes)
    shutil.copyfile(out / "chunks" / "part-000000.parquet", out / "chunks" / "part-000001.parquet")
    with pytest.raises(ResultsError, match="part-000001.parquet: designs 0..3, expected each of 4..7"):
        load(out)
    run(parse(SMALL), out, resume=True, log=quiet, tty=False, programs=PROGRAMS)
    pd.testing.assert_frame_equal(load(out), rows, check_exact=True)


@pytest.mark.parametrize("content", [b"[]", b"{}", b'{"config_hash": "x", "plan": [], "runs": []}',
                                     b"\xff\xfe\x00garbage", b"[" * 100000, b""])
def test_damaged_manifest_is_named(reference, tmp_path, content):
    out = copy(reference, tmp_path)
    (out / storage.MANIFEST).write_bytes(content)
    with pytest.raises(ResultsError, match=f"{out / storage.MANIFEST}: expected a sweep manifest"):
        load(out)
    with pytest.raises(ResultsError, match="expected a sweep manifest"):
        run(parse(SMALL), out, resume=True, log=quiet, tty=False, programs=PROGRAMS)


def test_refused_resume_names_the_changed_keys(reference):
    changed = {**SMALL, "seed": 6, "sampling": {"n": 4, "method": "sobol"}}
    with pytest.raises(ConfigError, match=r"changed: sampling\.method: \"uniform\" -> \"sobol\"; seed: 5 -> 6"):
        run(parse(changed), reference, resume=True, log=quiet, tty=False)


# --- 4. the lock and the temporaries ------------------------------------------------------------

def test_a_second_run_is_refused_naming_the_holder(reference, tmp_path):
    out = copy(reference, tmp_path)
    code = (f"import sys, time; sys.path.insert(0, {str(ROOT)!r}); from uavland_jax.sweep import storage; "
            f"storage.acquire({str(out)!r}); print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ResultsError, match=f"another run is writing there \\(pid {holder.pid} on "):
            run(parse(SMALL), out, resume=True, log=quiet, tty=False, programs=PROGRAMS)
        assert f"pid {holder.pid}" in storage.lock_holder(out)
        # a temporary of the live holder stays; one of a dead process of this host goes
        live = out / "chunks" / f".part-000001.parquet.tmp-{storage._HOST}-{holder.pid}-1"
        dead_pid = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                                  text=True).stdout.strip()
        dead = out / "chunks" / f".part-000002.parquet.tmp-{storage._HOST}-{dead_pid}-1"
        old_other_host = out / "summary" / ".part-000000.parquet.tmp-otherhost-1-1"
        fresh_other_host = out / "best" / ".part-000000.parquet.tmp-otherhost-2-1"
        for p in (live, dead, old_other_host, fresh_other_host):
            p.write_bytes(b"partial")
        os.utime(old_other_host, (time.time() - 7200, time.time() - 7200))
        assert storage.clean_temporaries(out) == 2
        assert live.exists() and fresh_other_host.exists() and not dead.exists() and not old_other_host.exists()
        (out / "notes.txt").write_text("a user's file")
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    assert storage.lock_holder(out) == ""
    m = run(parse(SMALL), out, resume=True, log=quiet, tty=False, programs=PROGRAMS)
    assert (out / "notes.txt").read_text() == "a user's file"  # never touched
    assert len(m["runs"]) == 2  # the reference run and this resume, none lost


# --- 3. sizes checked before allocating -----------------------------------------------------------

SIZE_CASES = [
    ("linspace", {"plant": {"l": {"linspace": [0.02, 0.12, 10**12]}}}, "linspace n: expected at most 1048576"),
    ("logspace", {"plant": {"l": {"logspace": [0.02, 0.12, 2**40]}}}, "logspace n: expected at most"),
    ("sampling.n", {"plant": {"l": {"uniform": [0.02, 0.12]}}, "sampling": {"n": 10**12}},
     "run.chunk_size: 65536 gives 15258790 chunks for 1000000000000 designs; expected at most 100000"),
    ("huge n", {"plant": {"l": {"uniform": [0.02, 0.12]}}, "sampling": {"n": 10**400}}, "designs"),
    ("grid product", {"plant": {"l": {"linspace": [0.02, 0.12, 2**20]}, "m": {"linspace": [0.3, 0.6, 2**20]},
                                "J_yy": {"linspace": [0.005, 0.008, 2**20]}}}, "expected at most 1125899906842624"),
    ("sobol table", {"plant": {"l": {"uniform": [0.02, 0.12]}}, "sampling": {"n": 10**9, "method": "sobol"},
                     "run": {"chunk_size": 1 << 26}}, "sampling.n: the sobol table of 1000000000 points needs 8 GB"),
    ("rows per chunk", {"run": {"chunk_size": 1 << 26}, "plant": {"l": {"uniform": [0.02, 0.12]}},
                        "sampling": {"n": 1 << 26}}, "run.chunk_size: 67108864 designs x 1 cases per chunk"),
    ("horizon", {"levels": ["hinge"], "scenario": {"timeout": 1e7}}, "scenario.timeout: a rollout of"),
    ("deep expression", {"params": {"f": "-" * 3000 + "1"}}, "nested too deeply"),
    ("long expression", {"params": {"f": "+".join(["1"] * 3000)}}, "expected at most 4000 characters"),
    ("huge literal", {"params": {"f": "1" + "0" * 400}}, "at most 40 digits"),
    ("huge number", {"params": {"f": 10**400}}, "params.f: expected a finite float64 number"),
    ("huge seed", {"seed": 10**400}, "seed: expected: less than"),
]


@pytest.mark.parametrize(("label", "change", "message"), SIZE_CASES, ids=[c[0] for c in SIZE_CASES])
def test_sizes_are_refused_before_anything_is_allocated(label, change, message, monkeypatch):
    monkeypatch.setenv("UAVLAND_MEMORY_LIMIT", "4")  # GB: the same budget on every host
    base = {"name": "big", "controllers": ["model_free"]}
    t = time.perf_counter()
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace("+", r"\+")):
        parse({**base, **change})
    assert time.perf_counter() - t < 5.0  # a message, not a build of 1e12 values


def test_dry_run_prints_the_memory_estimate(monkeypatch):
    from uavland_jax.sweep import dry_run

    monkeypatch.setenv("UAVLAND_MEMORY_LIMIT", "4")
    text = dry_run(parse(SMALL), time_it=False)
    assert "host memory (upper bound):" in text and "budget 4 GB" in text


def test_deeply_nested_toml_is_a_message(tmp_path):
    from uavland_jax.sweep import load_config

    path = tmp_path / "deep.toml"
    path.write_text('name = "x"\nplant = ' + "{a = " * 3000 + "1" + "}" * 3000 + "\n")
    with pytest.raises(ConfigError, match="nested too deeply|expected valid TOML"):
        load_config(path)
    path.write_bytes('name = "x"\n'.encode("utf-16"))
    with pytest.raises(ConfigError, match="expected UTF-8 text, found UTF-16"):
        load_config(path)
    path.write_bytes(b'name = "\xe9"\n')
    with pytest.raises(ConfigError, match="non-UTF-8 byte at offset 8"):
        load_config(path)


# --- 2. filters and expressions run no code -------------------------------------------------------

HOSTILE = [
    "@df.__class__.__init__.__globals__['os'].system('true')",
    "__import__('os').system('true')", "l.__class__", "l[0]", "(lambda: 1)()", "[x for x in l]",
    "f'{l}'", "(l := 1)", "open('x')", "l if m else m", "{1: 2}", "{l}", "*l", "l.real > 0", "sqrt(x=1)",
    "getattr(l, 'x')", "`l`", "l; m", "import os", "exec('1')", "eval('1')", "globals()", "...", "b'x' == l",
    "l in m", "l in [m]", "1j > l",
]


@pytest.mark.parametrize("text", HOSTILE)
def test_hostile_filters_are_rejected_before_evaluation(text):
    with pytest.raises(ValueError, match="expected|filter"):
        expressions.parse_filter(text)
    frame = pd.DataFrame({"l": [1.0], "m": [2.0]})
    with pytest.raises(ValueError):
        expressions.filter_frame(frame, text)


def _random_filter(rng, cols) -> str:
    """A random filter of the whitelisted grammar that pandas' query reads the same way."""
    def atom() -> str:
        kind = rng.integers(4)
        if kind == 0:
            return f"controller == {str(rng.choice(['coupled', 'decoupling', 'model_free']))!r}"
        if kind == 1:
            vals = sorted({str(v) for v in rng.choice(['coupled', 'decoupling', 'model_free'], 2)})
            return f"controller {'not in' if rng.integers(2) else 'in'} [{', '.join(repr(v) for v in vals)}]"
        a, b = rng.choice(cols, 2)
        op = rng.choice(["<", "<=", ">", ">=", "==", "!="])
        rhs = f"{rng.normal():.3f}" if rng.integers(2) else f"{b} * {rng.uniform(0.5, 2):.2f}"
        return f"{a} {op} {rhs}"

    def expr(depth: int) -> str:
        if depth == 0 or rng.uniform() < 0.3:
            return atom()
        if rng.uniform() < 0.2:
            return f"not ({expr(depth - 1)})"
        return f"({expr(depth - 1)}) {rng.choice(['and', 'or'])} ({expr(depth - 1)})"

    return expr(3)


def test_random_filters_select_what_pandas_query_selects():
    """200 random filters of the grammar against pandas' `query` (the reference: it reads the
    same syntax for these constructs) on a random frame with a categorical column."""
    rng = np.random.default_rng(0)
    n = 300
    frame = pd.DataFrame({"a": rng.normal(size=n), "b": rng.normal(size=n), "c": rng.normal(size=n),
                          "controller": pd.Categorical(rng.choice(["coupled", "decoupling", "model_free"], n))})
    frame.loc[rng.integers(0, n, 20), "a"] = np.nan
    for _ in range(200):
        text = _random_filter(rng, ["a", "b", "c"])
        got = expressions.filter_frame(frame, text)
        want = frame.query(text, engine="python")
        pd.testing.assert_frame_equal(got, want, obj=text)


def test_filter_messages():
    frame = pd.DataFrame({"l": [1.0, 2.0]})
    with pytest.raises(ValueError, match="unknown column 'nope'; expected one of \\['l'\\]"):
        expressions.filter_frame(frame, "nope > 1")
    with pytest.raises(ValueError, match="expected a condition"):
        expressions.filter_frame(frame, "l + 1")
    with pytest.raises(ValueError, match="sqrt\\(\\) takes 1 argument, found 0"):
        expressions.parse_filter("sqrt() > 1")


@pytest.mark.parametrize("text", ["sqrt()", "minimum(m)", "maximum(m, l, g)", "exp(*m)", "sqrt(m, m)"])
def test_wrong_argument_counts_are_config_errors(text):
    with pytest.raises(ConfigError, match="takes . argument"):
        parse({"name": "x", "controllers": ["model_free"], "params": {"f": text}})


# --- 7. messages of config mistakes ----------------------------------------------------------------

def test_config_messages_point_at_the_right_key():
    base = {"name": "x", "controllers": ["model_free"], "plant": {"l": {"linspace": [0.02, 0.12, 3]}}}

    def message(change) -> str:
        with pytest.raises(ConfigError) as err:
            parse({**base, **change})
        return str(err.value)

    text = message({"summary": {"nope": 1}})
    assert "summary.nope: unknown key; expected one of ['best', 'maps']" in text
    text = message({"summary": {"best": {"by": "alpha", "nope": 1}}})
    assert "expected one of ['by', 'k', 'order']" in text
    text = message({"summary": {"maps": [{"name": "a", "axes": ["l"], "bins": 0}]}})
    assert text.count("\n") == 1 and "summary.maps.0.bins: expected: greater than or equal to 1, found 0" in text
    text = message({"summary": {"maps": [{"name": "a", "axes": ["nope"]}]}})
    assert "summary.maps[0].axes: 'nope' is not a parameter of this sweep" in text


def test_sweep_and_tuning_configs_name_their_command(tmp_path):
    from uavland_jax.sweep import load_config as load_sweep
    from uavland_jax.tuning import ConfigError as TuneError
    from uavland_jax.tuning import load_config as load_tune

    tunes = sorted((ROOT / "tunes").glob("*.toml"))
    sweeps = sorted((ROOT / "sweeps").glob("*.toml"))
    assert tunes and sweeps
    for path in tunes:
        with pytest.raises(ConfigError, match=f"this is a tuning config .*uavland tune {path}"):
            load_sweep(path)
    for path in sweeps[:3]:
        with pytest.raises(TuneError, match=f"this is a sweep config .*uavland sweep {path}"):
            load_tune(path)
    # sweeps/ holds sweep configs only
    for path in sweeps:
        text = path.read_text()
        assert "[optimizer]" not in text and "\ncontroller =" not in text, path
