"""The demo sets aside a run of its own made under another task, instead of failing to resume it."""

from tsigl.demo import set_aside


def test_set_aside_renames_to_the_first_free_name(tmp_path):
    run = tmp_path / "tsigl"
    run.mkdir()
    (run / "config.json").write_text("{}")
    (tmp_path / "tsigl-old-1").mkdir()  # taken by an earlier one
    aside = set_aside(run)
    assert aside == tmp_path / "tsigl-old-2" and (aside / "config.json").read_text() == "{}"
    assert not run.exists()
