"""``pgmj analogy``: the analogy's tables and plot from the command line, outside the study."""

import imageio.v3 as iio

from pgmj import cli


def test_pgmj_analogy_prints_the_tables_and_writes_text_and_plot(tmp_path, capsys):
    out = tmp_path / "analogy"
    assert cli.main(["analogy", "--speed", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| pole (x, ẋ, θ, θ̇), F [N] | MuJoCo |" in printed and "kinematic bicycle" in printed
    text = (out / "analogy.md").read_text()
    assert "Produced by `pgmj analogy --speed 2 --out " in text and "![impulse responses](analogy-impulse.png)" in text
    image = iio.imread(out / "analogy-impulse.png")
    assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 500 and image[..., :3].std() > 10
    assert sorted(p.name for p in out.iterdir()) == ["analogy-impulse.png", "analogy.md"]  # no partial files


def test_pgmj_analogy_bad_speed_is_one_clear_error(tmp_path, capsys):
    assert cli.main(["analogy", "--speed", "-1", "--out", str(tmp_path / "a")]) == 2
    assert "--speed must be a positive" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
