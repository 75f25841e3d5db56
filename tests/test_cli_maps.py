"""``lmrace maps ...`` through Typer's CliRunner: output, files, and one-line errors."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_maps import serve
from typer.testing import CliRunner

from lmrace.cli import app
from lmrace.core.grid import load_map_yaml
from lmrace.core.maps import BUNDLED_MAPS_DIR, load_catalogue, read_centerline, write_track

PAPER_LENGTHS = {"aut": 95.3, "esp": 237.3, "gbr": 202.2}
"""Closed-loop lengths the issue asks ``maps list`` to show (m)."""
LENGTH_TOL = 0.5
BUNDLED = ("lmr1", "lmr2", "lmr3")
HEAVY_MODULES = ("scipy", "matplotlib", "numba", "cvxpy", "pooch")
"""Modules ``import lmrace.cli`` must not load (``lmrace --help`` stays fast)."""
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
GEN_LENGTH = 60.0


@pytest.fixture()
def env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str | None]:
    """An isolated environment: empty cwd, private cache, no $LMRACE_MAPS."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    return {
        "LMRACE_MAPS": None,
        "LMRACE_DATA_DIR": str(tmp_path / "data"),
        "LMRACE_FETCH_URL": None,
    }


def run(args: list[str], env: dict[str, str | None]):
    return CliRunner().invoke(app, args, env=env)


def assert_user_error(result, *fragments: str) -> str:
    """Exit 2, exactly one line on stderr, no traceback; return that line."""
    assert result.exit_code == 2, (result.stdout, result.stderr, result.exception)
    assert isinstance(result.exception, SystemExit)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output + result.stderr
    assert lines[0].startswith("error: ")
    for fragment in fragments:
        assert fragment in lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def gen_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("gen")
    write_track(folder, "gen", 21, length=GEN_LENGTH)
    return folder


@pytest.fixture()
def bad_dir(gen_dir: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "bad"
    folder.mkdir()
    for suffix in (".yaml", ".png", "_centerline.csv"):
        data = (gen_dir / f"gen{suffix}").read_bytes().replace(b"gen.png", b"bad.png")
        (folder / f"bad{suffix}").write_bytes(data)
    return folder


def table_rows(stdout: str) -> dict[str, list[str]]:
    """First line of each table row: name -> cells."""
    rows: dict[str, list[str]] = {}
    for line in stdout.splitlines():
        cells = [c.strip() for c in line.split("│")[1:-1]]
        if len(cells) >= 5 and cells[0]:
            rows.setdefault(cells[0], cells)
    return rows


# --------------------------------------------------------------------------- list


def test_list_real_bundled_and_fetchable(real_maps_dir, env) -> None:
    folder = real_maps_dir("aut")
    env["LMRACE_MAPS"] = str(folder)
    result = run(["maps", "list"], env)
    assert result.exit_code == 0, result.stderr
    rows = table_rows(result.stdout)
    for name, length in PAPER_LENGTHS.items():
        real_maps_dir(name)
        assert rows[name][1] == "path"
        assert float(rows[name][2]) == pytest.approx(length, abs=LENGTH_TOL)
        assert rows[name][4] in ("cw", "ccw")
    for name in BUNDLED:
        assert rows[name][1] == "bundled"
        assert 60.0 <= float(rows[name][2]) <= 150.0
    assert rows["mco"][1] == "fetchable"
    assert rows["Mexico City"][1] == "fetchable"
    assert set(load_catalogue().names()) <= set(rows)


def test_list_with_maps_dir_first(gen_dir: Path, env) -> None:
    result = run(["maps", "list", "--maps-dir", str(gen_dir)], env)
    assert result.exit_code == 0
    rows = table_rows(result.stdout)
    assert rows["gen"][1] == "path"
    assert float(rows["gen"][2]) == pytest.approx(GEN_LENGTH, abs=0.1)
    assert rows["gen"][3] == "2.00"


# --------------------------------------------------------------------------- show


def test_show_writes_png(gen_dir: Path, env, tmp_path: Path) -> None:
    out = tmp_path / "figs" / "gen.png"
    result = run(["maps", "show", "gen", "--maps-dir", str(gen_dir), "--out", str(out)], env)
    assert result.exit_code == 0, result.stderr
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]


def test_show_default_output_for_bundled_track(env) -> None:
    result = run(["maps", "show", "lmr1", "--dpi", "40"], env)
    assert result.exit_code == 0, result.stderr
    assert (Path.cwd() / "results" / "maps" / "lmr1.png").read_bytes()[:8] == PNG_MAGIC


def test_show_refuses_unknown_image_format(env, tmp_path: Path) -> None:
    out = tmp_path / "figs"
    result = run(["maps", "show", "lmr1", "--out", str(out / "x.xyz")], env)
    assert_user_error(result, "x.xyz", ".png")
    assert not out.exists()


# --------------------------------------------------------------------------- generate


def test_generate_writes_three_files(env, tmp_path: Path) -> None:
    out = tmp_path / "made"
    args = ["maps", "generate", "mytrack", "--seed", "4", "--length", "70", "--out", str(out)]
    result = run(args, env)
    assert result.exit_code == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "mytrack.png",
        "mytrack.yaml",
        "mytrack_centerline.csv",
    ]
    assert_user_error(run(args, env), "exists", "--force")
    assert run([*args, "--force"], env).exit_code == 0
    listed = table_rows(run(["maps", "list", "--maps-dir", str(out)], env).stdout)
    assert float(listed["mytrack"][2]) == pytest.approx(70.0, abs=0.1)


def test_generate_into_cwd_maps_is_found(env) -> None:
    assert run(["maps", "generate", "local", "--seed", "2", "--length", "60"], env).exit_code == 0
    assert (Path.cwd() / "maps" / "local.yaml").is_file()
    rows = table_rows(run(["maps", "list"], env).stdout)
    assert rows["local"][1] == "path"


def test_generate_from_recipe_remakes_bundled_track(env, tmp_path: Path) -> None:
    recipe = BUNDLED_MAPS_DIR / "lmr1" / "lmr1.recipe.yaml"
    out = tmp_path / "made"
    result = run(["maps", "generate", "--recipe", str(recipe), "--out", str(out)], env)
    assert result.exit_code == 0, result.stderr
    made, _ = read_centerline(out / "lmr1_centerline.csv")
    stored, _ = read_centerline(BUNDLED_MAPS_DIR / "lmr1" / "lmr1_centerline.csv")
    assert made.shape == stored.shape and abs(made - stored).max() <= 1e-6
    grid = load_map_yaml(out / "lmr1.yaml")
    assert (grid.occupied == load_map_yaml(BUNDLED_MAPS_DIR / "lmr1" / "lmr1.yaml").occupied).all()


def test_generate_from_recipe_writes_beside_it(env, tmp_path: Path) -> None:
    folder = tmp_path / "t"
    folder.mkdir()
    recipe = folder / "t.recipe.yaml"
    recipe.write_text("name: t\nseed: 2\nlength: 60\nwidth: 2\nresolution: 0.05\n")
    assert run(["maps", "generate", "--recipe", str(recipe)], env).exit_code == 0
    assert sorted(p.name for p in folder.iterdir()) == [
        "t.png",
        "t.recipe.yaml",
        "t.yaml",
        "t_centerline.csv",
    ]
    assert_user_error(run(["maps", "generate", "--recipe", str(recipe)], env), "--force")
    rows = table_rows(run(["maps", "list", "--maps-dir", str(tmp_path)], env).stdout)
    assert float(rows["t"][2]) == pytest.approx(60.0, abs=0.1)


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["x", "--recipe", "r.recipe.yaml"], "--recipe gives the name"),
        (["--seed", "1", "--recipe", "r.recipe.yaml"], "--recipe gives the name"),
        (["--recipe", "missing.recipe.yaml"], "cannot read recipe"),
        (["x"], "--seed"),
        ([], "NAME"),
    ],
)
def test_generate_bad_recipe_use(env, args: list[str], fragment: str) -> None:
    assert_user_error(run(["maps", "generate", *args], env), fragment)


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--width", "10"], "width"),
        (["--length", "3"], "length"),
    ],
)
def test_generate_bad_parameters(env, tmp_path: Path, extra: list[str], fragment: str) -> None:
    args = ["maps", "generate", "x", "--seed", "1", "--out", str(tmp_path), *extra]
    assert_user_error(run(args, env), fragment)


def test_generate_bad_name(env, tmp_path: Path) -> None:
    args = ["maps", "generate", "a/b", "--seed", "1", "--out", str(tmp_path)]
    assert_user_error(run(args, env), "'a/b'")


# --------------------------------------------------------------------------- bad input


def test_unknown_track(gen_dir: Path, env) -> None:
    line = assert_user_error(run(["maps", "show", "gne", "--maps-dir", str(gen_dir)], env))
    assert "'gne'" in line and str(gen_dir) in line and "close matches: gen" in line


def test_catalogue_track_not_on_disk(env) -> None:
    assert_user_error(run(["maps", "show", "mco"], env), "run `lmrace maps fetch mco`")


@pytest.mark.parametrize(
    ("file", "content", "fragment"),
    [
        ("bad_centerline.csv", b"0,0,1,1\n1,0,1,1\n1,1,1\n0,1,1,1\n", "line 3"),
        ("bad_centerline.csv", b"0,0,1,1\n1,0,1,1\n1,nan,1,1\n0,1,1,1\n", "not finite"),
        ("bad_centerline.csv", b"0,0,1,1\n1,0,1,1\n1,1,1,1\n", "at least 4"),
        ("bad.yaml", b"image: bad.png\nresolution: [\n", "malformed YAML"),
        ("bad.png", None, "not found"),
        ("bad.png", b"\x89PNG\r\n\x1a\nnot really", "bad.png"),
    ],
    ids=["columns", "nan", "few-points", "yaml", "missing-image", "corrupt-image"],
)
def test_bad_files_exit_2_one_line(
    bad_dir: Path, env, file: str, content: bytes | None, fragment: str
) -> None:
    target = bad_dir / file
    if content is None:
        target.unlink()
    else:
        target.write_bytes(content)
    result = run(["maps", "show", "bad", "--maps-dir", str(bad_dir)], env)
    assert str(bad_dir) in assert_user_error(result, fragment)
    listing = run(["maps", "list", "--maps-dir", str(bad_dir)], env)
    assert listing.exit_code == 0
    if file.endswith(".csv"):
        assert table_rows(listing.stdout)["bad"][2] == "unreadable"
        assert fragment in listing.stderr


# --------------------------------------------------------------------------- fetch


def publish_real(real_maps_dir, site: Path, name: str) -> None:
    """Serve the real copy of a paper track at its catalogue repository/commit/path."""
    folder = real_maps_dir(name)
    for item in load_catalogue().files_for(name):
        target = site / item.repository / item.commit / item.path
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(folder / Path(item.path).name, target)


def test_fetch_success(real_maps_dir, env, tmp_path: Path) -> None:
    site = tmp_path / "site"
    publish_real(real_maps_dir, site, "aut")
    cache = tmp_path / "cache"
    with serve(site) as (base_url, requests):
        env["LMRACE_FETCH_URL"] = base_url
        result = run(["maps", "fetch", "AUT", "--cache-dir", str(cache)], env)
    assert result.exit_code == 0, result.stderr
    assert len(requests) == 3
    assert sorted(p.name for p in cache.iterdir() if not p.name.startswith(".")) == [
        "aut.png",
        "aut.yaml",
        "aut_centerline.csv",
    ]
    rows = table_rows(run(["maps", "list", "--cache-dir", str(cache)], env).stdout)
    assert rows["aut"][1] == "cache"
    assert float(rows["aut"][2]) == pytest.approx(PAPER_LENGTHS["aut"], abs=LENGTH_TOL)


def test_fetch_uses_data_dir_cache(real_maps_dir, env, tmp_path: Path) -> None:
    site = tmp_path / "site"
    publish_real(real_maps_dir, site, "aut")
    with serve(site) as (base_url, _):
        env["LMRACE_FETCH_URL"] = base_url
        assert run(["maps", "fetch", "aut"], env).exit_code == 0
    assert (Path(env["LMRACE_DATA_DIR"]) / "tracks" / "aut.yaml").is_file()
    assert run(["maps", "show", "aut", "--dpi", "40"], env).exit_code == 0


@pytest.mark.parametrize(
    ("setup", "fragment"),
    [("missing", "HTTP 404"), ("corrupt", "checksum mismatch"), ("slow", "timed out")],
)
def test_fetch_failures(env, tmp_path: Path, setup: str, fragment: str) -> None:
    site = tmp_path / "site"
    item = load_catalogue().files_for("aut")[0]
    if setup == "corrupt":
        target = site / item.repository / item.commit / item.path
        target.parent.mkdir(parents=True)
        target.write_text("image: not the real file\n")
    cache = tmp_path / "cache"
    with serve(site, delay=2.0 if setup == "slow" else 0.0) as (base_url, _):
        env["LMRACE_FETCH_URL"] = base_url
        args = ["maps", "fetch", "aut", "--cache-dir", str(cache), "--timeout", "0.3"]
        assert_user_error(run(args, env), fragment)
    leftovers = [p for p in cache.rglob("*") if p.is_file() and ".lmrace" not in p.parts]
    assert leftovers == []


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["maps", "fetch", "atu"], "close matches: aut"),
        (["maps", "fetch"], "--all"),
        (["maps", "fetch", "aut", "--all"], "not both"),
    ],
)
def test_fetch_bad_arguments(env, args: list[str], fragment: str) -> None:
    assert_user_error(run(args, env), fragment)


# --------------------------------------------------------------------------- start-up


def test_cli_import_stays_light() -> None:
    code = (
        "import sys, lmrace.cli\n"
        f"print(','.join(m for m in {HEAVY_MODULES!r} if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "", f"`import lmrace.cli` loads {done.stdout.strip()}"


def test_help_runs() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "lmrace", "--help"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0 and "maps" in done.stdout
    done = subprocess.run(
        [sys.executable, "-m", "lmrace", "maps", "--help"], capture_output=True, text=True
    )
    assert done.returncode == 0
    for command in ("list", "show", "fetch", "generate"):
        assert command in done.stdout
