"""Finding, reading, fetching and generating tracks (lmrace.core.maps)."""

from __future__ import annotations

import contextlib
import hashlib
import shutil
import threading
import tomllib
from collections.abc import Iterator
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from lmrace.core import maps
from lmrace.core.grid import MapFormatError, load_map_yaml
from lmrace.core.io import atomic_path, write_bytes_atomic, write_text_atomic
from lmrace.core.maps import (
    BUNDLED_MAPS_DIR,
    CatalogueFile,
    FetchError,
    TrackFormatError,
    TrackGenerationError,
    UnknownTrackError,
    check_track,
    fetch,
    find_track,
    generate_track,
    list_tracks,
    load_catalogue,
    load_circuit,
    read_centerline,
    read_recipe,
    search_path,
    write_track,
)
from lmrace.core.maps.generator import _segments_cross
from lmrace.core.track import Track

SEED = 11
LENGTH = 60.0
"""Short generated tracks keep the tests fast (m)."""
SPACE_NAME = "Name With Space"
SLOW_SECONDS = 2.0
"""How long the loopback server stalls on a 'slow' file (s)."""
FETCH_TIMEOUT = 0.3
"""Client timeout used against the stalling server (s)."""
POLL_SECONDS = 0.02
"""Shutdown poll interval of the loopback server (s)."""
REPO = "owner/tracks repo"
COMMIT = "0123456789abcdef0123456789abcdef01234567"
BUNDLED = ("lmr1", "lmr2", "lmr3")
CENTERLINE_TOLERANCE = 1e-6
"""How far a regenerated centre line may be from the stored one (m): the CSV keeps
micrometres."""


def one_line(exc: pytest.ExceptionInfo[BaseException]) -> str:
    message = str(exc.value)
    assert "\n" not in message and message
    return message


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with one generated paper-layout track, 'gen'."""
    folder = tmp_path_factory.mktemp("paper")
    write_track(folder, "gen", SEED, length=LENGTH)
    return folder


def make_racetracks(paper_dir: Path, root: Path, folder_name: str, stem: str) -> Path:
    """Copy the generated 'gen' track into ``root/folder_name/stem_*`` (racetracks layout)."""
    folder = root / folder_name
    folder.mkdir(parents=True)
    shutil.copy(paper_dir / "gen.png", folder / f"{stem}_map.png")
    yaml_text = (paper_dir / "gen.yaml").read_text().replace("gen.png", f"{stem}_map.png")
    (folder / f"{stem}_map.yaml").write_text(yaml_text)
    body = (paper_dir / "gen_centerline.csv").read_text()
    (folder / f"{stem}_centerline.csv").write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n" + body)
    (folder / f"{stem}_raceline.csv").write_text(
        "# id\n# s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2\n0.0; 0; 0; 0; 0; 1; 0\n"
    )
    return folder


@pytest.fixture()
def bad_dir(paper_dir: Path, tmp_path: Path) -> Path:
    """A copy of the 'gen' track as 'bad', for the tests to break."""
    for suffix in (".yaml", ".png", "_centerline.csv"):
        text = (paper_dir / f"gen{suffix}").read_bytes()
        if suffix == ".yaml":
            text = text.replace(b"gen.png", b"bad.png")
        (tmp_path / f"bad{suffix}").write_bytes(text)
    return tmp_path


# --------------------------------------------------------------------------- io


def test_atomic_writers(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "a.txt"
    write_text_atomic(target, "one\n")
    assert target.read_text() == "one\n"
    write_bytes_atomic(target, b"two")
    assert target.read_bytes() == b"two"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_bytes() == b"two"
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.txt"]


def test_an_interrupt_just_after_the_temporary_file_is_made_leaves_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import lmrace.core.io as io

    made = io._create_empty

    def made_then_interrupted(path: Path) -> None:
        made(path)
        raise KeyboardInterrupt

    monkeypatch.setattr(io, "_create_empty", made_then_interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_text_atomic(tmp_path / "a.txt", "one\n")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- layouts


def test_paper_layout_loads(paper_dir: Path) -> None:
    source = find_track("gen", [paper_dir])
    assert source.layout == "paper" and source.where == "path"
    assert source.yaml_path == paper_dir / "gen.yaml"
    circuit = load_circuit(source)
    assert circuit.track.length == pytest.approx(LENGTH, rel=1e-3)
    assert circuit.grid.resolution == pytest.approx(maps.DEFAULT_RESOLUTION)


@pytest.mark.parametrize(
    ("folder_name", "stem", "query"),
    [
        ("Gen", "Gen", "gen"),
        (SPACE_NAME, "NameWithSpace", SPACE_NAME),
        (SPACE_NAME, "NameWithSpace", "namewithspace"),
    ],
)
def test_racetracks_layout_loads(
    paper_dir: Path, tmp_path: Path, folder_name: str, stem: str, query: str
) -> None:
    folder = make_racetracks(paper_dir, tmp_path, folder_name, stem)
    source = find_track(query, [tmp_path])
    assert source.layout == "racetracks"
    assert source.name == folder_name
    assert source.centerline_path == folder / f"{stem}_centerline.csv"
    assert source.raceline_path == folder / f"{stem}_raceline.csv"
    circuit = load_circuit(source)
    reference = load_circuit(find_track("gen", [paper_dir]))
    assert circuit.track.length == pytest.approx(reference.track.length, abs=1e-6)
    assert np.array_equal(circuit.grid.occupied, reference.grid.occupied)


def test_racetracks_folder_given_directly(paper_dir: Path, tmp_path: Path) -> None:
    folder = make_racetracks(paper_dir, tmp_path, "Solo", "Solo")
    assert find_track("solo", [folder]).layout == "racetracks"


@pytest.mark.parametrize("columns", [1, 3, 5, 6])
def test_centerline_needs_4_or_2_columns(tmp_path: Path, columns: int) -> None:
    """A 3-column file used to be read as a total width: now neither 2 nor 4 is an error."""
    bad = tmp_path / "bad.csv"
    bad.write_text("".join(",".join(["1.0"] * columns) + "\n" for _ in range(6)))
    with pytest.raises(maps.TrackFormatError, match="expected 4 comma-separated columns"):
        read_centerline(bad)


def test_two_column_centre_line_gets_its_widths_from_the_map(tmp_path: Path) -> None:
    """x, y only: the widths are measured on the map along the normals."""
    source = find_track("lmr1", [BUNDLED_MAPS_DIR])
    full = maps.load_circuit(source)
    folder = tmp_path / "t"
    folder.mkdir()
    for suffix in (".yaml", ".png"):
        (folder / f"lmr1{suffix}").write_bytes(source.yaml_path.with_suffix(suffix).read_bytes())
    points = full.track.points
    text = "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in points)
    (folder / "lmr1_centerline.csv").write_text(text)
    measured = maps.load_circuit(find_track("lmr1", [folder]))
    # the generator's corridor is width/2 = 1 m each side, in 0.05 m cells
    np.testing.assert_allclose(measured.track.widths, full.track.widths, atol=0.06)


def test_bundled_tracks_found() -> None:
    for name in BUNDLED:
        source = find_track(name, [BUNDLED_MAPS_DIR])
        assert source.where == "bundled" and source.layout == "paper"
        track = maps.load_track(source)
        assert 60.0 <= track.length <= 150.0
        assert check_track(track) is None


@pytest.mark.parametrize("name", BUNDLED)
def test_recipe_remakes_bundled_track(name: str) -> None:
    folder = BUNDLED_MAPS_DIR / name
    recipe = read_recipe(folder / f"{name}.recipe.yaml")
    assert recipe.name == name
    points, widths, grid = generate_track(
        recipe.name, recipe.seed, recipe.length, recipe.width, recipe.resolution
    )
    stored_points, stored_widths = read_centerline(folder / f"{name}_centerline.csv")
    assert points.shape == stored_points.shape
    assert np.abs(points - stored_points).max() <= CENTERLINE_TOLERANCE
    assert np.abs(widths - stored_widths).max() <= CENTERLINE_TOLERANCE
    stored = load_map_yaml(folder / f"{name}.yaml")
    assert np.array_equal(grid.occupied, stored.occupied)
    assert stored.resolution == pytest.approx(recipe.resolution)
    assert stored.origin == pytest.approx(grid.origin)


def test_packaging_leaves_the_package_list_to_setup_py() -> None:
    """setup.py installs the top-level maps/ folder as lmrace._maps (BUNDLED_MAPS_DIR); a
    package list in pyproject.toml would override setup.py's and drop the tracks."""
    pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
    config = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]
    assert "packages" not in config and "package-dir" not in config
    assert "*/*" in config["package-data"]["lmrace._maps"]


def test_recipe_files_are_not_tracks(tmp_path: Path) -> None:
    shutil.copy(BUNDLED_MAPS_DIR / "lmr1" / "lmr1.recipe.yaml", tmp_path)
    assert [r.name for r in list_tracks([tmp_path]) if r.where != "fetchable"] == []


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("name: x\nseed: 1\nlength: 60\nwidth: 2\n", "missing key 'resolution'"),
        ("name: x\nseed: 1\nlength: 60\nwidth: 2\nresolution: 0.05\nspeed: 3\n", "'speed'"),
        ("name: x\nseed: 1.5\nlength: 60\nwidth: 2\nresolution: 0.05\n", "'seed' must be"),
        ("name: x\nseed: 1\nlength: long\nwidth: 2\nresolution: 0.05\n", "'length' must"),
        ("- name\n- seed\n", "a recipe is a mapping"),
        ("name: [unclosed\n", "cannot read recipe"),
    ],
)
def test_malformed_recipe(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "x.recipe.yaml"
    path.write_text(text)
    with pytest.raises(TrackGenerationError) as exc:
        read_recipe(path)
    message = one_line(exc)
    assert str(path) in message and expected in message


# --------------------------------------------------------------------------- search order


def test_search_path_order_and_dedup(tmp_path: Path) -> None:
    a, b, c, d, e = (tmp_path / n for n in "abcde")
    assert search_path([a], [b, c], tmp_path / "maps", d, e) == [a, b, c, tmp_path / "maps", d, e]
    assert search_path([a, a], [a, b], None, None, None) == [a, b]


def test_first_folder_wins(paper_dir: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    write_track(other, "gen", SEED + 1, length=LENGTH + 10.0)
    folders = search_path([other], [paper_dir], None, BUNDLED_MAPS_DIR, None)
    assert find_track("gen", folders).yaml_path == other / "gen.yaml"
    folders = search_path([paper_dir], [other], None, BUNDLED_MAPS_DIR, None)
    assert find_track("gen", folders).yaml_path == paper_dir / "gen.yaml"
    rows = {r.name: r for r in list_tracks(folders)}
    assert rows["gen"].length == pytest.approx(LENGTH, rel=1e-3)
    assert rows["lmr1"].where == "bundled"
    assert rows["Austin"].where == "fetchable"


# --------------------------------------------------------------------------- generator


def test_generator_is_deterministic(tmp_path: Path) -> None:
    first, second, third = tmp_path / "1", tmp_path / "2", tmp_path / "3"
    write_track(first, "g", 3, length=LENGTH)
    write_track(second, "g", 3, length=LENGTH)
    write_track(third, "g", 4, length=LENGTH)
    for name in ("g.yaml", "g.png", "g_centerline.csv"):
        assert (first / name).read_bytes() == (second / name).read_bytes()
    assert (first / "g_centerline.csv").read_bytes() != (third / "g_centerline.csv").read_bytes()


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_generator_constraints(seed: int) -> None:
    points, widths, grid = generate_track("g", seed, length=LENGTH)
    track = Track(points, widths)
    s = np.linspace(0.0, track.length, 20000, endpoint=False)
    assert np.abs(track.curvature_at(s)).max() <= 1.0 / maps.MIN_RADIUS
    assert check_track(track) is None
    assert track.length == pytest.approx(LENGTH, rel=1e-3)
    # Closed and evenly spaced: the gap from the last point to the first is one step.
    steps = np.linalg.norm(np.diff(np.vstack([points, points[:1]]), axis=0), axis=1)
    assert steps.max() < 1.5 * maps.CENTERLINE_SPACING
    assert np.allclose(widths.sum(axis=1), maps.DEFAULT_WIDTH)
    # Starts at the origin heading +x, like the paper's tracks.
    assert np.array_equal(points[0], [0.0, 0.0])
    assert abs(track.start_pose[2]) < 1e-2
    # Occupied border all around.
    assert grid.occupied[0].all() and grid.occupied[-1].all()
    assert grid.occupied[:, 0].all() and grid.occupied[:, -1].all()


def test_generated_map_is_free_along_the_centre_line(paper_dir: Path) -> None:
    circuit = load_circuit(find_track("gen", [paper_dir]))
    track, grid = circuit.track, circuit.grid
    s = np.linspace(0.0, track.length, 5000, endpoint=False)
    half = maps.DEFAULT_WIDTH / 2.0
    margin = 2 * grid.resolution
    side = np.where(np.arange(s.size) % 2, 1.0, -1.0)[:, None]
    inside = track.at(s) + side * (half - margin) * track.normal_at(s)
    for pts, occupied in (
        (track.at(s), False),
        (inside, False),
        (track.at(s) + (half + margin) * track.normal_at(s), True),
        (track.at(s) - (half + margin) * track.normal_at(s), True),
    ):
        rows, cols, ok = grid.world_to_cell(pts)
        assert ok.all()
        assert (grid.occupied[rows, cols] == occupied).all()


def test_checks_detect_bad_tracks() -> None:
    theta = np.linspace(0.0, 2.0 * np.pi, 400, endpoint=False) + 0.01
    tight = Track(np.column_stack([np.cos(theta), np.sin(theta)]), np.full((400, 2), 0.5))
    assert "radius" in check_track(tight)
    eight = 10.0 * np.column_stack([np.sin(theta), np.sin(theta) * np.cos(theta)])
    assert _segments_cross([eight])
    assert not _segments_cross([10.0 * np.column_stack([np.cos(theta), np.sin(theta)])])


@pytest.mark.parametrize(
    "kwargs",
    [{"length": 5.0}, {"width": 0.0}, {"width": 3.5}, {"resolution": 2.0}],
)
def test_generator_rejects_bad_parameters(kwargs: dict[str, float]) -> None:
    with pytest.raises(TrackGenerationError):
        generate_track("g", 1, **kwargs)


@pytest.mark.parametrize("name", ["a/b", "../x", "", "x_map", ".hidden"])
def test_write_track_rejects_unsafe_names(tmp_path: Path, name: str) -> None:
    with pytest.raises(TrackGenerationError):
        write_track(tmp_path, name, 1, length=LENGTH)


def test_write_track_refuses_to_overwrite(paper_dir: Path) -> None:
    with pytest.raises(TrackGenerationError, match="exists"):
        write_track(paper_dir, "gen", SEED, length=LENGTH)


# --------------------------------------------------------------------------- bad input


def test_unknown_track_message(paper_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(UnknownTrackError) as exc:
        find_track("gne", [paper_dir, tmp_path / "nowhere"])
    message = one_line(exc)
    assert "'gne'" in message
    assert str(paper_dir) in message and str(tmp_path / "nowhere") in message
    assert "close matches: gen" in message


def test_catalogue_track_not_on_disk_says_fetch(tmp_path: Path) -> None:
    with pytest.raises(UnknownTrackError) as exc:
        find_track("ESP", [tmp_path])
    assert "run `lmrace maps fetch esp`" in one_line(exc)
    with pytest.raises(UnknownTrackError) as exc:
        find_track("mexicocity", [tmp_path])
    assert "lmrace maps fetch 'Mexico City'" in one_line(exc)


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("0,0,1,1\n1,0,1,1\n1,1,1\n0,1,1,1\n", "line 3: expected 4 columns"),
        ("# header\n0,0,1,1\n1,0,1,1\n1,nan,1,1\n0,1,1,1\n", "line 4, column 2"),
        ("0,0,1,1\n1,0,inf,1\n1,1,1,1\n0,1,1,1\n", "not finite"),
        ("0,0,1,1\n1,zero,1,1\n1,1,1,1\n0,1,1,1\n", "'zero' is not a number"),
        ("0,0,1,1\n1,0,1,1\n1,1,1,1\n", "3 centre-line point(s)"),
        ("0,0,1,1\n1,0,-1,1\n1,1,1,1\n0,1,1,1\n", "line 2: negative track width"),
        ("0 0 1 1\n1 0 1 1\n1 1 1 1\n0 1 1 1\n", "line 1: expected 4 comma-separated"),
        ("0,0,1,1\n0,0,1,1\n1,1,1,1\n0,1,1,1\n", "repeats a point"),
    ],
)
def test_malformed_centerline(bad_dir: Path, body: str, expected: str) -> None:
    csv = bad_dir / "bad_centerline.csv"
    csv.write_text(body)
    with pytest.raises(TrackFormatError) as exc:
        load_circuit(find_track("bad", [bad_dir]))
    message = one_line(exc)
    assert str(csv) in message
    assert expected in message


def test_missing_centerline(bad_dir: Path) -> None:
    (bad_dir / "bad_centerline.csv").unlink()
    with pytest.raises(TrackFormatError) as exc:
        load_circuit(find_track("bad", [bad_dir]))
    assert "bad_centerline.csv: centre-line file not found" in one_line(exc)


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: (d / "bad.yaml").write_text("image: [unclosed\n"), "malformed YAML"),
        (lambda d: (d / "bad.yaml").write_text("image: bad.png\n"), "missing key"),
        (lambda d: (d / "bad.png").unlink(), "not found"),
        (lambda d: (d / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage"), "bad.png"),
    ],
    ids=["malformed-yaml", "incomplete-yaml", "missing-image", "corrupt-image"],
)
def test_bad_map_files(bad_dir: Path, mutate, expected: str) -> None:
    mutate(bad_dir)
    with pytest.raises(MapFormatError) as exc:
        load_circuit(find_track("bad", [bad_dir]))
    message = one_line(exc)
    assert str(bad_dir / "bad.yaml") in message and expected in message


def test_list_reports_unreadable_track(bad_dir: Path) -> None:
    (bad_dir / "bad_centerline.csv").write_text("1,2,3\n")
    rows = {r.name: r for r in list_tracks([bad_dir])}
    assert rows["bad"].error is not None and "line 1" in rows["bad"].error


# --------------------------------------------------------------------------- catalogue


def test_embedded_catalogue() -> None:
    catalogue = load_catalogue()
    names = catalogue.names()
    assert names[:4] == ["aut", "esp", "gbr", "mco"]
    assert "Mexico City" in names and len(names) == 27
    assert catalogue.lookup("MexicoCity") == "Mexico City"
    shared = Path(__file__).resolve().parents[2] / "shared" / "maps" / "catalogue.csv"
    if shared.is_file():
        assert shared.read_bytes() == maps.CATALOGUE_PATH.read_bytes()


def test_catalogue_urls_and_cache_paths(tmp_path: Path) -> None:
    catalogue = load_catalogue()
    mexico = catalogue.files_for("Mexico City")[0]
    assert mexico.url() == (
        "https://raw.githubusercontent.com/f1tenth/f1tenth_racetracks/"
        "b95c4eff766f6367d66b310ea20cd2c9563712c0/Mexico%20City/MexicoCity_centerline.csv"
    )
    assert mexico.cache_path(tmp_path) == tmp_path / "Mexico City" / "MexicoCity_centerline.csv"
    aut = catalogue.files_for("aut")[0]
    assert aut.cache_path(tmp_path) == tmp_path / "aut.yaml"


def test_malformed_catalogue(tmp_path: Path) -> None:
    bad = tmp_path / "cat.csv"
    bad.write_text(",".join(maps.CATALOGUE_COLUMNS) + "\npaper,x,o/r,c,maps/x.yaml,12,nothex\n")
    with pytest.raises(maps.CatalogueError, match="line 2: sha256"):
        load_catalogue(bad)


# --------------------------------------------------------------------------- fetching


class _Handler(SimpleHTTPRequestHandler):
    """Serves a folder; stalls on paths containing 'slow' (or on all, by ``delay``) until
    the server stops; records the request paths."""

    counter: list[str]
    delay: float = 0.0
    stop: threading.Event

    def do_GET(self) -> None:
        self.counter.append(self.path)
        stall = SLOW_SECONDS if "slow" in self.path else self.delay
        if stall and self.stop.wait(stall):
            return  # the test is over: do not write to a socket the client has closed
        try:
            super().do_GET()
        except (BrokenPipeError, ConnectionResetError):
            pass

    def log_message(self, *args: object) -> None:
        pass


class _QuietServer(ThreadingHTTPServer):
    def handle_error(self, request: object, client_address: object) -> None:
        pass  # a client that gave up (timeout test) is expected, not an error


@contextlib.contextmanager
def serve(root: Path, delay: float = 0.0) -> Iterator[tuple[str, list[str]]]:
    """Serve ``root`` on a loopback port; yield (base URL pattern, list of request paths).

    Handlers stalled by ``delay`` or a 'slow' path are released when the block exits, so
    no server thread outlives the test (and writes to another test's stderr).
    """
    requests: list[str] = []
    stop = threading.Event()
    handler = type("Handler", (_Handler,), {"counter": requests, "delay": delay, "stop": stop})
    server = _QuietServer(("127.0.0.1", 0), partial(handler, directory=str(root)))
    server.daemon_threads = False
    thread = threading.Thread(target=server.serve_forever, args=(POLL_SECONDS,), daemon=True)
    thread.start()
    try:
        port = server.server_address[1]
        yield f"http://127.0.0.1:{port}/{{repository}}/{{commit}}/{{path}}", requests
    finally:
        stop.set()
        server.shutdown()
        server.server_close()  # joins the handler threads (daemon_threads is False)


def publish(
    paper_dir: Path,
    site: Path,
    rows: list[str],
    collection: str,
    track: str,
    files: dict[str, bytes],
    corrupt: str | None = None,
    absent: str | None = None,
) -> None:
    """Put ``files`` (repo path -> bytes) under the fake site and add catalogue rows."""
    for path, data in files.items():
        sha = hashlib.sha256(data).hexdigest()
        rows.append(f"{collection},{track},{REPO},{COMMIT},{path},{len(data)},{sha}")
        if path == absent:
            continue
        target = site / REPO / COMMIT / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data + b"tampered" if path == corrupt else data)


@pytest.fixture()
def fake_site(paper_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A fake raw-file site and its catalogue: good, corrupt, absent and slow tracks."""
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    site = tmp_path / "site"
    gen = {s: (paper_dir / f"gen{s}").read_bytes() for s in (".yaml", ".png", "_centerline.csv")}
    rows = [",".join(maps.CATALOGUE_COLUMNS)]
    publish(paper_dir, site, rows, "paper", "gen", {f"maps/gen{s}": d for s, d in gen.items()})
    spaced = {
        f"{SPACE_NAME}/NameWithSpace_map.yaml": gen[".yaml"].replace(
            b"gen.png", b"NameWithSpace_map.png"
        ),
        f"{SPACE_NAME}/NameWithSpace_map.png": gen[".png"],
        f"{SPACE_NAME}/NameWithSpace_centerline.csv": b"# x_m, y_m, w_tr_right_m, w_tr_left_m\n"
        + gen["_centerline.csv"],
    }
    publish(paper_dir, site, rows, "racetracks", SPACE_NAME, spaced)
    for name, kwargs in (
        ("corrupt", {"corrupt": "maps/corrupt.png"}),
        ("absent", {"absent": "maps/absent.png"}),
        ("slow", {}),
    ):
        files = {
            f"maps/{name}{s}": d.replace(b"gen.png", f"{name}.png".encode()) for s, d in gen.items()
        }
        publish(paper_dir, site, rows, "paper", name, files, **kwargs)
    catalogue_path = tmp_path / "catalogue.csv"
    catalogue_path.write_text("\n".join(rows) + "\n")
    return site, load_catalogue(catalogue_path)


def cache_files(cache: Path) -> list[str]:
    """Every file in the cache except the lock and manifest folder."""
    return sorted(
        str(p.relative_to(cache))
        for p in cache.rglob("*")
        if p.is_file() and maps.CACHE_META_DIR not in p.parts
    )


def test_fetch_success_and_cache_hit(fake_site, tmp_path: Path) -> None:
    site, catalogue = fake_site
    cache = tmp_path / "cache"
    events: list[tuple[str, str]] = []
    with serve(site) as (base_url, requests):
        sources = fetch(
            ["gen", "namewithspace"],
            cache,
            base_url,
            FETCH_TIMEOUT,
            catalogue=catalogue,
            progress=lambda f, e: events.append((f.path, e)),
        )
        assert len(requests) == 6
        assert "%20" in requests[-1]
        assert [s.name for s in sources] == ["gen", SPACE_NAME]
        assert all(s.where == "cache" for s in sources)
        assert cache_files(cache) == sorted(
            [
                "gen.yaml",
                "gen.png",
                "gen_centerline.csv",
                f"{SPACE_NAME}/NameWithSpace_map.yaml",
                f"{SPACE_NAME}/NameWithSpace_map.png",
                f"{SPACE_NAME}/NameWithSpace_centerline.csv",
            ]
        )
        for item in catalogue.files_for("gen") + catalogue.files_for(SPACE_NAME):
            assert maps.sha256_of(item.cache_path(cache)) == item.sha256
        assert load_circuit(find_track(SPACE_NAME, [cache])).track.length == pytest.approx(
            LENGTH, rel=1e-3
        )
        events.clear()
        fetch(
            ["gen"],
            cache,
            base_url,
            FETCH_TIMEOUT,
            catalogue=catalogue,
            progress=lambda f, e: events.append((f.path, e)),
        )
        assert len(requests) == 6
        assert {e for _, e in events} == {"cached"}
    assert (cache / maps.CACHE_META_DIR / "sources" / "gen.json").is_file()


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("absent", "HTTP 404"),
        ("corrupt", "checksum mismatch"),
        ("slow", "timed out"),
    ],
)
def test_fetch_failures_leave_nothing(fake_site, tmp_path: Path, name: str, expected: str) -> None:
    site, catalogue = fake_site
    cache = tmp_path / "cache"
    with serve(site) as (base_url, _), pytest.raises(FetchError) as exc:
        fetch([name], cache, base_url, FETCH_TIMEOUT, catalogue=catalogue)
    assert expected in one_line(exc)
    assert cache_files(cache) == []
    assert not [p for p in cache.rglob("*.tmp*")]


def test_fetch_refused_connection(fake_site, tmp_path: Path) -> None:
    _, catalogue = fake_site
    with pytest.raises(FetchError) as exc:
        fetch(
            ["gen"],
            tmp_path / "c",
            "http://127.0.0.1:9/{repository}/{commit}/{path}",
            FETCH_TIMEOUT,
            catalogue=catalogue,
        )
    assert "download failed" in one_line(exc)


def test_fetch_failure_keeps_previous_copy(fake_site, tmp_path: Path) -> None:
    site, catalogue = fake_site
    cache = tmp_path / "cache"
    with serve(site) as (base_url, _):
        fetch(["gen"], cache, base_url, FETCH_TIMEOUT, catalogue=catalogue)
    (cache / "gen.png").write_bytes(b"damaged")
    (site / REPO / COMMIT / "maps" / "gen.png").write_bytes(b"also wrong")
    with serve(site) as (base_url, _), pytest.raises(FetchError, match="checksum"):
        fetch(["gen"], cache, base_url, FETCH_TIMEOUT, catalogue=catalogue)
    assert (cache / "gen.png").read_bytes() == b"damaged"
    assert (cache / "gen.yaml").is_file()


def test_fetch_unknown_name(fake_site, tmp_path: Path) -> None:
    _, catalogue = fake_site
    with pytest.raises(UnknownTrackError) as exc:
        fetch(["gne"], tmp_path, catalogue=catalogue)
    assert "close matches: gen" in one_line(exc)


def test_concurrent_fetches_of_one_track(fake_site, tmp_path: Path) -> None:
    site, catalogue = fake_site
    cache = tmp_path / "cache"
    results: list[object] = []

    def worker(base_url: str) -> None:
        try:
            results.append(fetch(["gen"], cache, base_url, 10.0, catalogue=catalogue))
        except Exception as exc:
            results.append(exc)

    with serve(site, delay=0.05) as (base_url, requests):
        threads = [threading.Thread(target=worker, args=(base_url,)) for _ in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    assert all(isinstance(r, list) for r in results), results
    assert len(requests) == len(catalogue.files_for("gen"))
    for item in catalogue.files_for("gen"):
        assert maps.sha256_of(item.cache_path(cache)) == item.sha256
    assert cache_files(cache) == ["gen.png", "gen.yaml", "gen_centerline.csv"]


def test_catalogue_file_url_quotes_everything() -> None:
    item = CatalogueFile("racetracks", "A B", "o/r r", "c0", "A B/x#1.csv", 1, "0" * 64)
    assert (
        item.url("http://h/{repository}/{commit}/{path}") == "http://h/o/r%20r/c0/A%20B/x%231.csv"
    )


def test_loaded_grid_matches_generated(tmp_path: Path) -> None:
    source = write_track(tmp_path, "rt", 9, length=LENGTH)
    _, _, grid = generate_track("rt", 9, length=LENGTH)
    loaded = load_map_yaml(source.yaml_path)
    assert np.array_equal(loaded.occupied, grid.occupied)
    assert loaded.origin == pytest.approx(grid.origin)
