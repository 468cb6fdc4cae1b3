"""Hard input: the config and data loaders never crash or hang, and refuse non-physical values.

Every failure is one line naming the file or the ``tail.`` key (and the allowed range). A fuzz
run over a fixed set of mutated default configs (byte- and value-level) checks that loading
either returns a config or raises that one-line ConfigError, within a time bound; explicit
tests cover each defect measured in issue 10.
"""

from __future__ import annotations

import copy
import os
import random
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import yaml

from tail_buffet_ros.io import cache
from tail_buffet_ros.aero.model import build_aero_model
from tail_buffet_ros.buffet.spectra import CrossSpectrum
from tail_buffet_ros.exceptions import ConfigError, DataFileError
from tail_buffet_ros.config.tail import TailConfig, default_config_path, load_config, parse_config
from tail_buffet_ros.buffet.psd_file import read_cross_spectrum, write_cross_spectrum
from tail_buffet_ros.structure.memory import check_fe_memory, fe_dof_count, fe_memory_estimate
from tail_buffet_ros.structure.assembly import assemble
from tail_buffet_ros.structure.electrodes import build_electrode_system
from tail_buffet_ros.structure.fe_model import solve_fe_model
from tail_buffet_ros.structure.materials import piezo_stress_form, stress_to_strain
from tail_buffet_ros.structure.mesh import build_mesh

from conftest import ROOT, raw_with

DEFAULT_TEXT = default_config_path().read_text()
#: Seconds one load may take before the fuzz test calls it a hang.
CASE_SECONDS = 5.0


class Hang(Exception):
    """The guarded call overran its time limit."""


@contextmanager
def time_limit(seconds: float):
    """Raise :class:`Hang` in the guarded block after ``seconds`` (SIGALRM, main thread)."""

    def on_alarm(signum, frame):
        raise Hang(f"over {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def assert_one_line(err: Exception, *names: str, limit: int = 400) -> str:
    """The message of ``err`` is one short line mentioning at least one of ``names``."""
    msg = str(err)
    assert "\n" not in msg and "\r" not in msg, msg[:500]
    assert len(msg) < limit, (len(msg), msg[:500])
    assert any(n in msg for n in names), (names, msg)
    return msg


def config_error(path: Path) -> str:
    with time_limit(CASE_SECONDS), pytest.raises(ConfigError) as info:
        load_config(path)
    return assert_one_line(info.value, str(path))


def write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(content.encode() if isinstance(content, str) else content)
    return path


def dump(raw) -> str:
    return yaml.safe_dump(raw, sort_keys=False)


# --------------------------------------------------------------------------- fuzz generator


def alias_bomb(levels: int = 9, width: int = 10) -> str:
    """The classic "billion laughs": ``width ** levels`` strings from a few kilobytes."""
    lines = ['l0: &l0 ["lol"]']
    for k in range(1, levels + 1):
        lines.append(f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def _leaves(node, prefix=()):
    """(path, value) of every scalar of a parsed config (matrix entries included)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, prefix + (i,))
    else:
        yield prefix, node


def _set_path(raw, path, value):
    node = raw
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


EXTREMES = [
    1e308,
    -1e308,
    1e-308,
    5e-324,
    0.0,
    -0.0,
    -1.0,
    float("nan"),
    float("inf"),
    -float("inf"),
    10**400,
    -(10**30),
    "1e9",
    "",
    "x" * 5000,
    [],
    [1.0, 2.0],
    [[1.0] * 6] * 6,
    {},
    {"a": 1},
    None,
    True,
]
MATERIAL_KEYS = [
    ("material", "E"),
    ("material", "rho"),
    ("piezo", "rho"),
    ("piezo", "thickness"),
    ("geometry", "thickness"),
    ("geometry", "span"),
    ("geometry", "root_chord"),
]


def _byte_mutant(rng: random.Random, raw) -> bytes:
    data = DEFAULT_TEXT.encode()
    kind = rng.randrange(10)
    if kind == 0:  # random bytes overwritten
        buf = bytearray(data)
        for _ in range(rng.randint(1, 20)):
            buf[rng.randrange(len(buf))] = rng.randrange(256)
        return bytes(buf)
    if kind == 1:  # invalid UTF-8 sequences inserted
        at = rng.randrange(len(data))
        bad = rng.choice([b"\xff", b"\xc3\x28", b"\xe2\x82", b"\xf0\x28\x8c\xbc", b"\xed\xa0\x80"])
        return data[:at] + bad + data[at:]
    if kind == 2:  # UTF-16 with a BOM (valid), possibly cut to an odd length or a lone surrogate
        enc = codec = rng.choice(["utf-16", "utf-16-le"])
        out = DEFAULT_TEXT.encode(codec)
        if enc == "utf-16-le" or rng.random() < 0.5:
            out = out[: rng.randrange(len(out))]
        if rng.random() < 0.3:
            out += b"\x00\xd8"  # unpaired high surrogate
        return out
    if kind == 3:  # truncation
        return data[: rng.randrange(len(data))]
    if kind == 4:  # deep nesting in flow style or block style
        depth = rng.choice([30, 33, 100, 1000, 20000])
        if rng.random() < 0.5:
            value = "[" * depth + "1" + "]" * depth
        else:
            value = "{a: " * depth + "1" + "}" * depth
        return DEFAULT_TEXT.replace("rho: 2765.0", f"rho: {value}").encode()
    if kind == 5:  # huge integers and floats
        digits = rng.choice([99, 101, 400, 4301, 5000, 100000])
        number = rng.choice(
            ["9" * digits, "-" + "9" * digits, "1" * digits + ".5", "1e" + "9" * 20]
        )
        key = rng.choice(["E: 40.0e9", "n_chord: 28", "seed: 1", "thickness: 0.0005"])
        return DEFAULT_TEXT.replace(key, key.split(":")[0] + ": " + number, 1).encode()
    if kind == 6:  # alias bombs, recursive aliases, many aliases
        choice = rng.randrange(3)
        if choice == 0:
            bomb = alias_bomb(rng.randint(5, 9), rng.randint(5, 10))
        elif choice == 1:
            bomb = "bomb: &r [1, *r]\n"
        else:
            bomb = "x: &x 1\nmany: [" + ", ".join(["*x"] * 500) + "]\n"
        return (DEFAULT_TEXT + bomb).encode()
    if kind == 7:  # lines deleted, duplicated or re-indented
        lines = DEFAULT_TEXT.splitlines()
        for _ in range(rng.randint(1, 5)):
            i = rng.randrange(len(lines))
            op = rng.randrange(3)
            if op == 0:
                del lines[i]
            elif op == 1:
                lines.insert(i, lines[i])
            else:
                lines[i] = " " * rng.randint(1, 5) + lines[i]
        return "\n".join(lines).encode()
    if kind == 8:  # YAML oddities: tags, timestamps, anchors, merge keys, sets, multi-doc
        odd = rng.choice(
            [
                "!!python/object:os.system 'echo hi'",
                "2001-02-30",
                "!!binary notbase64!",
                "!!set {a, b}",
                "&a {<<: *a}",
                "{[1, 2]: 3}",
                ".nan",
                "0x1F",
                "0o17",
                "1_000",
                "190:20:30",
                "~",
                "'\x00'",
            ]
        )
        key = rng.choice(["E: 40.0e9", "n_chord: 28", "name: PIC141", "airspeed: 50.0"])
        text = DEFAULT_TEXT.replace(key, key.split(":")[0] + ": " + odd, 1)
        if rng.random() < 0.2:
            text += "\n---\nsecond: document\n"
        return text.encode()
    # kind 9: random printable garbage appended
    junk = "".join(rng.choice("[]{}:,&*!|>'\"-?#%@` \n\t") for _ in range(rng.randint(1, 200)))
    return (DEFAULT_TEXT + junk).encode()


def _value_mutant(rng: random.Random, raw) -> bytes:
    out = copy.deepcopy(raw)
    kind = rng.randrange(6)
    if kind == 0:  # a random leaf replaced by an extreme or a wrong type
        leaves = list(_leaves(out))
        path, _ = rng.choice(leaves)
        _set_path(out, path, copy.deepcopy(rng.choice(EXTREMES)))
    elif kind == 1:  # a random number negated
        leaves = [(p, v) for p, v in _leaves(out) if isinstance(v, (int, float)) and v]
        path, value = rng.choice(leaves)
        _set_path(out, path, -value)
    elif kind == 2:  # material values scaled by huge or small factors
        section, key = rng.choice(MATERIAL_KEYS)
        out[section][key] = out[section][key] * rng.choice([1e-12, 1e-6, 1e-3, 1e3, 1e6, 1e12])
    elif kind == 3:  # piezo matrices scaled, made asymmetric, indefinite or singular
        form = out["piezo"]["stress_form"]
        name = rng.choice(["c_E", "e", "eps_S"])
        m = np.array(form[name], dtype=float)
        op = rng.randrange(5)
        if op == 0:
            m = m * rng.choice([-1.0, 1e-12, 1e-3, 1e3, 1e12])
        elif op == 1 and m.shape[0] == m.shape[1]:
            m[0, 1] += abs(m).max()  # asymmetric
        elif op == 2 and m.shape[0] == m.shape[1]:
            m[0, 0] = -m[0, 0]  # indefinite
        elif op == 3:
            m[:] = 0.0
        else:
            m[rng.randrange(m.shape[0]), rng.randrange(m.shape[1])] = rng.choice([-1e308, 1e308])
        form[name] = m.tolist()
    elif kind == 4:  # a key deleted or an unknown one added (possibly not a string)
        section = rng.choice([k for k, v in out.items() if isinstance(v, dict)])
        if rng.random() < 0.5 and out[section]:
            del out[section][rng.choice(list(out[section]))]
        else:
            out[section][rng.choice(["typo", 1, None, 2.5])] = 1
    else:  # the mesh or the number of patches/sensors blown up (validated, not built)
        if rng.random() < 0.5:
            out["mesh"] = {"n_chord": rng.choice([0, 1, 401, 10**6]), "n_span": 28}
        else:
            out["sensors"] = [{"name": f"s{i}", "x": 0.3, "y": 0.1} for i in range(300)]
    return yaml.safe_dump(out, sort_keys=False, allow_unicode=False).encode()


N_FUZZ = 320


def fuzz_cases(raw):
    """A fixed, seeded list of (case id, YAML bytes)."""
    cases = []
    for seed in range(N_FUZZ):
        rng = random.Random(seed)
        mutate = _byte_mutant if seed % 2 == 0 else _value_mutant
        cases.append((seed, mutate(rng, raw)))
    return cases


def test_fuzzed_configs_load_or_fail_in_one_line(default_raw, tmp_path):
    accepted, refused, slowest = 0, 0, 0.0
    for seed, data in fuzz_cases(default_raw):
        path = write(tmp_path, f"mutant_{seed}.yaml", data)
        t0 = time.perf_counter()
        try:
            with time_limit(CASE_SECONDS):
                result = load_config(path)
        except ConfigError as err:
            assert_one_line(err, str(path), "tail.")
            refused += 1
        except Hang:
            pytest.fail(f"mutant {seed} hangs the loader")
        except Exception as err:  # noqa: BLE001 - any other exception is the defect under test
            pytest.fail(f"mutant {seed}: {type(err).__name__}: {str(err)[:300]}")
        else:
            assert isinstance(result, TailConfig)
            accepted += 1
        slowest = max(slowest, time.perf_counter() - t0)
        path.unlink()
    print(f"fuzz: {accepted} accepted, {refused} refused, slowest {slowest:.3f} s")
    assert accepted + refused == N_FUZZ
    # The set exercises both outcomes: harmless mutations load, broken ones are refused.
    assert accepted >= 20 and refused >= 150, (accepted, refused)
    assert slowest < 2.0


def test_accepted_mutants_build_a_physical_model(default_raw, tmp_path):
    """Three value mutants the loader accepts give finite, positive frequencies (coarse mesh)."""
    built = 0
    for seed in range(1, 2 * N_FUZZ, 2):
        data = _value_mutant(random.Random(seed), default_raw)
        raw = yaml.safe_load(data)
        if not isinstance(raw, dict):
            continue
        raw["mesh"] = {"n_chord": 10, "n_span": 10}
        raw["modal"] = {"n_modes": 4, "n_modes_computed": 6}
        try:
            cfg = parse_config(raw)
        except ConfigError:
            continue
        if not cfg.patches or len(cfg.patches) > 9:
            continue
        fe = solve_fe_model(cfg)
        assert np.all(np.isfinite(fe.freq_hz)) and np.all(fe.freq_hz > 0.1), (seed, fe.freq_hz)
        assert np.all(np.isfinite(fe.static_uz)) and np.abs(fe.static_uz).max() < 1e-3
        built += 1
        if built == 3:
            break
    assert built == 3


# --------------------------------------------------------------------------- measured defects


def test_alias_bomb_is_refused_fast_with_a_short_message(tmp_path):
    text = alias_bomb()
    assert 500 < len(text) < 9000
    path = write(tmp_path, "bomb.yaml", DEFAULT_TEXT + text)
    t0 = time.perf_counter()
    msg = config_error(path)
    assert time.perf_counter() - t0 < 1.0
    assert "alias" in msg and "lol" not in msg


def test_recursive_alias_is_refused(tmp_path):
    msg = config_error(write(tmp_path, "rec.yaml", DEFAULT_TEXT + "r: &r [1, *r]\n"))
    assert "recursive" in msg and "line" in msg


def test_aliases_of_whole_values_still_work(tmp_path, default_raw):
    """A modest use of anchors (the same coherence for both axes) is not mistaken for a bomb."""
    text = DEFAULT_TEXT.replace(
        "coherence: {chordwise: 3.0, spanwise: 3.0}",
        "coherence: &coh {chordwise: 3.0, spanwise: 3.0}",
    )
    cfg = load_config(write(tmp_path, "anchors.yaml", text))
    assert cfg.buffet.synthetic.coherence.chordwise == 3.0
    text = DEFAULT_TEXT + "x: &x 1.0\n" + "y: [" + ", ".join(["*x"] * 150) + "]\n"
    # under the alias limit: the loader reads it, the schema names the unknown key
    assert "unknown key tail.x" in config_error(write(tmp_path, "many.yaml", text))


def test_5000_digit_integer(tmp_path):
    path = write(tmp_path, "big.yaml", DEFAULT_TEXT.replace("E: 40.0e9", "E: " + "9" * 5000))
    msg = config_error(path)
    line = DEFAULT_TEXT.splitlines().index("  E: 40.0e9") + 1
    assert "5000 characters" in msg and f"line {line}:" in msg and "99999" not in msg
    # 99 digits pass the loader but not the range, shown by size (float() does not overflow)
    path = write(tmp_path, "big2.yaml", DEFAULT_TEXT.replace("E: 40.0e9", "E: " + "9" * 99))
    assert "tail.material.E = <integer of about 100 digits> is invalid" in config_error(path)


def test_int_beyond_float_range_from_a_mapping(default_raw):
    raw = raw_with(default_raw, material={"E": 10**400, "nu": 0.3, "rho": 2700.0})
    with pytest.raises(ConfigError) as info:
        parse_config(raw)
    msg = assert_one_line(info.value, "tail.material.E")
    assert "digits" in msg and "a finite number" in msg


def test_deep_nesting(tmp_path):
    deep = "[" * 100000 + "]" * 100000
    msg = config_error(
        write(tmp_path, "deep.yaml", DEFAULT_TEXT.replace("rho: 2765.0", "rho: " + deep))
    )
    assert "nesting deeper than" in msg


def test_invalid_utf8_and_utf16(tmp_path):
    msg = config_error(write(tmp_path, "u8.yaml", DEFAULT_TEXT.encode()[:300] + b"\xff\xfe\xfd"))
    assert "not UTF-8 text" in msg and "offset 300" in msg
    utf16 = DEFAULT_TEXT.encode("utf-16")
    assert load_config(write(tmp_path, "u16.yaml", utf16)).material.E == 40e9
    msg = config_error(write(tmp_path, "u16bad.yaml", utf16[:-1]))
    assert "not UTF-16 text" in msg


def test_yaml_syntax_error_is_one_line(tmp_path):
    msg = config_error(write(tmp_path, "syntax.yaml", "geometry: [1, 2\nmesh: {\n"))
    assert "is not valid YAML (line" in msg


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory"])
def test_non_regular_files_are_named_as_such(tmp_path, kind):
    if kind == "fifo":
        path = tmp_path / "tail.yaml"
        os.mkfifo(path)
    elif kind == "dev_zero":
        path = Path("/dev/zero")
    else:
        path = tmp_path
    t0 = time.perf_counter()
    msg = config_error(path)
    assert time.perf_counter() - t0 < 1.0
    assert "is not a regular file" in msg and "does not exist" not in msg


def test_oversized_config_file(tmp_path):
    path = write(tmp_path, "huge.yaml", DEFAULT_TEXT + "#" * (1 << 20) + "\n")
    assert "allowed: at most 1048576 bytes" in config_error(path)


def _piezo_raw(default_raw, **stress):
    raw = copy.deepcopy(default_raw)
    raw["piezo"]["stress_form"].update(stress)
    return raw


def _parse_error(raw) -> str:
    with pytest.raises(ConfigError) as info:
        parse_config(raw)
    return assert_one_line(info.value, "tail.")


def test_non_positive_definite_c_E(default_raw):
    c = np.array(default_raw["piezo"]["stress_form"]["c_E"])
    c[0, 1] = c[1, 0] = -1e308
    msg = _parse_error(_piezo_raw(default_raw, c_E=c.tolist()))
    assert msg.startswith(
        "config: tail.piezo.stress_form.c_E is invalid; allowed: a symmetric positive-definite "
        "6x6 matrix"
    )
    assert "smallest eigenvalue -1e+308 Pa" in msg
    c = np.array(default_raw["piezo"]["stress_form"]["c_E"])
    c[0, 2] *= 1.5  # asymmetric
    assert "not symmetric: [0][2]" in _parse_error(_piezo_raw(default_raw, c_E=c.tolist()))
    c = np.array(default_raw["piezo"]["stress_form"]["c_E"]) * 1e3  # 1e14 Pa: no solid
    assert "largest eigenvalue" in _parse_error(_piezo_raw(default_raw, c_E=c.tolist()))


def test_piezo_rho_1e30_and_thickness_1e_9(default_raw):
    raw = copy.deepcopy(default_raw)
    raw["piezo"]["rho"] = 1e30
    assert "tail.piezo.rho = 1e+30 is invalid; allowed: 10 <= value <= 25000 (kg/m^3)" in (
        _parse_error(raw)
    )
    raw = copy.deepcopy(default_raw)
    raw["geometry"]["thickness"] = 1e-9
    assert "tail.geometry.thickness = 1e-09 is invalid; allowed: 1e-05 <= value" in (
        _parse_error(raw)
    )
    raw["geometry"]["thickness"] = 0.1  # 0.4 of the 0.25 m tip chord
    assert "at most 0.25 x the smaller chord" in _parse_error(raw)


def test_e_times_1e12(default_raw):
    e = (np.array(default_raw["piezo"]["stress_form"]["e"]) * 1e12).tolist()
    msg = _parse_error(_piezo_raw(default_raw, e=e))
    assert "tail.piezo.stress_form.e is invalid; allowed: entries of magnitude <= 100" in msg


def test_permittivity_range(default_raw):
    eps = (np.array(default_raw["piezo"]["stress_form"]["eps_S"]) * 1e6).tolist()
    assert "tail.piezo.stress_form.eps_S is invalid" in _parse_error(
        _piezo_raw(default_raw, eps_S=eps)
    )


def test_strain_form_needs_coupling_below_one(default_raw):
    """PIC141 in the strain form loads; with d tripled Eq. (5) gives an indefinite eps_S."""
    strain = stress_to_strain(piezo_stress_form(parse_config(default_raw).piezo))
    raw = copy.deepcopy(default_raw)
    form = {"s_E": strain.s_E.tolist(), "d": strain.d.tolist(), "eps_T": strain.eps_T.tolist()}
    raw["piezo"] = dict(raw["piezo"], voigt_order="ieee", strain_form=form)
    del raw["piezo"]["stress_form"]
    back = piezo_stress_form(parse_config(raw).piezo)
    np.testing.assert_allclose(back.e, piezo_stress_form(parse_config(default_raw).piezo).e)
    raw["piezo"]["strain_form"]["d"] = (3 * strain.d).tolist()
    msg = _parse_error(raw)
    assert "tail.piezo.strain_form.d is invalid; allowed: coupling" in msg


def test_fe_dof_estimate_matches_the_built_model(default_raw):
    cfg = parse_config(raw_with(default_raw, mesh={"n_chord": 8, "n_span": 8}))
    tm = build_mesh(cfg)
    system = build_electrode_system(assemble(cfg, tm), tm)
    assert fe_dof_count(cfg) == pytest.approx(system.K.shape[0], rel=0.05)


def test_400_by_400_mesh_is_refused_before_building(default_raw):
    cfg = parse_config(raw_with(default_raw, mesh={"n_chord": 400, "n_span": 400}))
    n_dof, need = fe_memory_estimate(cfg)
    assert n_dof > 3e6 and need > 50e9
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        solve_fe_model(cfg)
    assert time.perf_counter() - t0 < 0.5
    msg = assert_one_line(info.value, "tail.mesh.n_chord")
    assert "400 x 400" in msg and "GB available" in msg
    # the same check passes the default mesh on a machine with 2 GB free, refuses it at 100 MB
    default = parse_config(default_raw)
    check_fe_memory(default, available=2e9)
    with pytest.raises(ConfigError, match="28 x 28"):
        check_fe_memory(default, available=100e6)


def test_huge_panel_grid_is_refused_before_building(default_raw):
    raw = copy.deepcopy(default_raw)
    raw["aero"]["panels"] = {"n_chord": 200, "n_span": 200}
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        with cache.disabled():
            build_aero_model(parse_config(raw))
    assert time.perf_counter() - t0 < 0.5
    assert "tail.aero.panels" in assert_one_line(info.value, "tail.aero.panels")


def _cli(config: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tail_buffet_ros.cli.main", "model", "--config", str(config)]
        + ["--json", "--no-cache"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )


@pytest.mark.parametrize("case", ["bomb", "mesh"])
def test_cli_exits_2_with_one_error_line(tmp_path, default_raw, case):
    if case == "bomb":
        path = write(tmp_path, "bomb.yaml", DEFAULT_TEXT + alias_bomb())
    else:
        raw = raw_with(default_raw, mesh={"n_chord": 400, "n_span": 400})
        path = write(tmp_path, "mesh.yaml", dump(raw))
    proc = _cli(path)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tail-buffet: error:"), proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr


# --------------------------------------------------------------------------- measured PSD files


def small_spectrum() -> CrossSpectrum:
    """Two key points on the default planform, a Hermitian non-negative S_FF at 4 frequencies."""
    omega = np.array([1.0, 2.0, 3.0, 4.0])
    S = np.empty((4, 2, 2), dtype=complex)
    for k, w in enumerate(omega):
        S[k] = [[2.0 / w, 0.5j / w], [-0.5j / w, 1.0 / w]]
    points = np.array([[0.2, 0.1, 0.0], [0.35, 0.3, 0.0]])
    return CrossSpectrum(omega=omega, S=S, points=points, areas=np.array([0.05, 0.04]))


def psd_error(path: Path) -> str:
    with time_limit(CASE_SECONDS), pytest.raises(DataFileError) as info:
        read_cross_spectrum(path)
    return assert_one_line(info.value, str(path))


def test_psd_round_trip_still_reads(tmp_path):
    s = small_spectrum()
    for suffix in (".npz", ".csv"):
        back = read_cross_spectrum(write_cross_spectrum(tmp_path / f"ok{suffix}", s))
        np.testing.assert_allclose(back.S, s.S, rtol=1e-15)
        np.testing.assert_allclose(back.points, s.points)


def test_truncated_and_empty_npz(tmp_path):
    path = write_cross_spectrum(tmp_path / "t.npz", small_spectrum())
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 30, 10):
        path.write_bytes(data[:cut])
        assert "not a readable .npz" in psd_error(path)
    path.write_bytes(b"")
    assert "not a readable .npz" in psd_error(path)
    np.savez(path)  # a valid archive without arrays
    assert "missing arrays ['S_FF', 'omega', 'points']" in psd_error(path)


def test_npz_object_array_is_not_unpickled(tmp_path):
    s = small_spectrum()
    path = tmp_path / "obj.npz"
    np.savez(path, omega=s.omega, S_FF=s.S, points=np.array([{"x": 1}, None], dtype=object))
    assert "points has dtype object; allowed: a numeric array" in psd_error(path)


def test_zero_spectrum(tmp_path):
    s = small_spectrum()
    path = tmp_path / "zero.npz"
    np.savez(path, omega=s.omega, S_FF=np.zeros_like(s.S), points=s.points)
    assert "S_FF is zero at every frequency" in psd_error(path)


@pytest.mark.parametrize(
    "areas, expect",
    [
        ([np.nan, 0.04], "areas[0] = nan is invalid"),
        ([0.05, -0.04], "areas[1] = -0.04 is invalid"),
        ([0.05, 0.04, 0.03], "areas must be (N,) = (2,)"),
    ],
)
def test_bad_areas(tmp_path, areas, expect):
    s = small_spectrum()
    path = tmp_path / "areas.npz"
    np.savez(path, omega=s.omega, S_FF=s.S, points=s.points, areas=np.array(areas))
    assert expect in psd_error(path)


def test_complex_points(tmp_path):
    s = small_spectrum()
    path = tmp_path / "cpts.npz"
    np.savez(path, omega=s.omega, S_FF=s.S, points=s.points + 0.1j)
    assert "points has dtype complex128; allowed: real numbers" in psd_error(path)
    np.savez(path, omega=s.omega + 0j, S_FF=s.S, points=s.points)
    assert "omega has dtype complex128" in psd_error(path)


def test_csv_duplicates(tmp_path):
    s = small_spectrum()
    path = write_cross_spectrum(tmp_path / "dup.csv", s)
    lines = path.read_text().splitlines()
    psd_rows = [i for i, line in enumerate(lines) if line.startswith("psd,")]
    row = lines[psd_rows[3]]
    # an identical repeat is read once
    path.write_text("\n".join(lines + [row]) + "\n")
    np.testing.assert_allclose(read_cross_spectrum(path).S, s.S, rtol=1e-15)
    # a conflicting repeat is refused, naming both lines
    fields = row.split(",")
    fields[4] = repr(float(fields[4]) * 10)
    path.write_text("\n".join(lines + [",".join(fields)]) + "\n")
    msg = psd_error(path)
    assert f"line {len(lines) + 1}" in msg and f"conflicts with line {psd_rows[3] + 1}" in msg
    # a conflicting point row too
    path.write_text("\n".join(lines + ["point,1,0.9,0.9"]) + "\n")
    assert "conflicts with line 3" in psd_error(path)


def test_csv_nan_entry_is_named_by_line(tmp_path):
    path = write_cross_spectrum(tmp_path / "nan.csv", small_spectrum())
    lines = path.read_text().splitlines()
    lines[5] = ",".join(lines[5].split(",")[:4] + ["nan", "0"])
    path.write_text("\n".join(lines) + "\n")
    assert "line 6" in psd_error(path)


def test_csv_huge_point_count_does_not_allocate(tmp_path):
    rows = [f"point,{i},0.2,0.1" for i in range(20000)] + ["psd,1.0,0,0,1.0,0.0"]
    path = write(tmp_path, "many.csv", "\n".join(rows) + "\n")
    t0 = time.perf_counter()
    assert "do not give every entry" in psd_error(path)
    assert time.perf_counter() - t0 < 2.0


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "directory"])
def test_psd_non_regular_files(tmp_path, kind):
    path = tmp_path / "sff.npz"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "dev_zero":
        os.symlink("/dev/zero", path)
    else:
        path.mkdir()
    msg = psd_error(path)
    assert "is not a regular file" in msg and "does not exist" not in msg


def test_psd_missing_file_is_still_missing(tmp_path):
    assert "none.npz does not exist" in psd_error(tmp_path / "none.npz")
