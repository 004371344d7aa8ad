"""Where ``bench plan`` finds its MovingAI data: the resolution order (--data, $DFCOA_DATA,
shared/data beside the repository), the scenario-file names (``<map>.map.scen``, ``<map>.scen``,
``<map>-random-1.scen``), and one-line errors naming what was looked for."""

from __future__ import annotations

import shutil

import pytest

from dfcoa_net.bench.data import DataError, DataLookup, movingai_maps, resolve_data
from dfcoa_net.bench.plan import run_plan_bench
from dfcoa_net.maps import MapError, load_movingai_scen


def _copy(shared_data, folder, map_name: str, scen_name: str | None, src: str = "empty-8-8"):
    """A copy of one shared map (and its scenarios, under another name) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(shared_data / "movingai" / f"{src}.map", folder / map_name)
    if scen_name is not None:
        shutil.copy(shared_data / "movingai" / f"{src}-random-1.scen", folder / scen_name)
    return folder / map_name


@pytest.mark.parametrize("scen_name", ["tiny.map.scen", "tiny.scen", "tiny-random-1.scen"])
def test_each_scenario_naming_is_found(shared_data, tmp_path, scen_name):
    m = _copy(shared_data, tmp_path, "tiny.map", scen_name)
    assert movingai_maps(tmp_path) == [(m, tmp_path / scen_name)]
    assert movingai_maps(m) == [(m, tmp_path / scen_name)]  # a single .map too


def test_movingai_own_naming_comes_first(shared_data, tmp_path):
    m = _copy(shared_data, tmp_path, "tiny.map", "tiny-random-1.scen")
    shutil.copy(tmp_path / "tiny-random-1.scen", tmp_path / "tiny.map.scen")
    assert movingai_maps(m) == [(m, tmp_path / "tiny.map.scen")]


def test_a_map_without_scenarios_gets_a_note_not_silence(shared_data, tmp_path):
    _copy(shared_data, tmp_path, "lonely.map", None)
    kept = _copy(shared_data, tmp_path, "tiny.map", "tiny.map.scen")
    notes: list[str] = []
    assert movingai_maps(tmp_path, note=notes.append) == [(kept, tmp_path / "tiny.map.scen")]
    assert len(notes) == 1 and "\n" not in notes[0]
    assert str(tmp_path / "lonely.map") in notes[0] and "lonely.map.scen" in notes[0]
    with pytest.raises(DataError, match=r"lonely\.map: no scenario file \(looked for "
                       r"lonely\.map\.scen, lonely\.scen, lonely-random-1\.scen\)"):
        movingai_maps(tmp_path / "lonely.map")


def test_a_folder_with_no_usable_map_is_an_error(shared_data, tmp_path):
    _copy(shared_data, tmp_path, "lonely.map", None)
    with pytest.raises(DataError, match="no .map file with a scenario file"):
        movingai_maps(tmp_path)


def test_resolution_order(shared_data, tmp_path):
    a = tmp_path / "a"
    _copy(shared_data, a, "tiny.map", "tiny.map.scen")
    b = tmp_path / "b" / "movingai"
    _copy(shared_data, b, "other.map", "other.scen")
    lookup = DataLookup(environ={"DFCOA_DATA": str(b.parent)}, beside_repo=(shared_data,))
    assert resolve_data(a, lookup) == a  # --data first
    assert resolve_data(None, lookup) == b  # then $DFCOA_DATA (its movingai/ subfolder)
    lookup = DataLookup(environ={}, beside_repo=(tmp_path / "nothing", shared_data))
    assert resolve_data(None, lookup) == shared_data / "movingai"  # then beside the repo


def test_missing_data_names_what_was_looked_for(tmp_path):
    gone = tmp_path / "gone"
    with pytest.raises(DataError, match=rf"^--data {gone}: no such file or directory$"):
        resolve_data(gone, DataLookup(environ={}, beside_repo=()))
    with pytest.raises(DataError, match=rf"^DFCOA_DATA={gone}: no such file or directory$"):
        resolve_data(None, DataLookup(environ={"DFCOA_DATA": str(gone)}, beside_repo=()))
    with pytest.raises(DataError) as err:
        resolve_data(None, DataLookup(environ={}, beside_repo=(gone,)))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("no MovingAI data:")
    assert "DFCOA_DATA not set" in msg and str(gone) in msg and "--data DIR" in msg
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(DataError, match="not a MovingAI .map file or a folder"):
        resolve_data(tmp_path / "notes.txt", DataLookup(environ={}, beside_repo=()))
    with pytest.raises(DataError, match=r"no \.map files in it or in .*movingai"):
        resolve_data(tmp_path, DataLookup(environ={}, beside_repo=()))


def test_a_bad_scenario_row_names_file_and_line(tmp_path):
    p = tmp_path / "bad.map.scen"
    p.write_text("version 1\n0\tbad.map\t8\t8\t1\t1\t2\t2\t1.4\n0\tbad.map\t8\t8\tx\t1\t2\t2\t1\n")
    with pytest.raises(MapError, match=rf"{p}:3: expected 'bucket map width"):
        load_movingai_scen(p)
    with pytest.raises(MapError, match="cannot read"):
        load_movingai_scen(tmp_path / "none.scen")


def test_a_scenario_cell_off_the_map_is_refused(shared_data, tmp_path):
    m = _copy(shared_data, tmp_path, "tiny.map", None)
    (tmp_path / "tiny.map.scen").write_text("version 1\n0\ttiny.map\t8\t8\t1\t1\t9\t2\t8\n")
    with pytest.raises(MapError, match=r"tiny\.map\.scen: .*cell \(9, 2\) is outside"):
        run_plan_bench(maps=[m], rows_per_map=1, repeats=1, use_pyastar=False)
