from alphaspace.cli import main


def test_generate_then_validate(tmp_path, capsys):
    out = tmp_path / "ds"
    code = main(
        [
            "generate",
            "--out",
            str(out),
            "--samples",
            "60",
            "--mix",
            "place=1,stack=1,move=1",
            "--encoding",
            "compact",
            "--workers",
            "1",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "wrote 60 samples" in printed and "place 20" in printed
    assert main(["validate", str(out)]) == 0
    assert "no violations" in capsys.readouterr().out


def test_errors_are_reported_not_raised(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nothing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["generate", "--out", str(tmp_path / "x"), "--samples", "0"]) == 2
    assert "--samples must be at least 1" in capsys.readouterr().err


def test_render_reports_a_bad_episode_file(tmp_path, capsys):
    missing = tmp_path / "missing.json"
    out = str(tmp_path / "scene.png")
    assert main(["render", "--episode", str(missing), "--out", out]) == 2
    assert f"--episode {missing}: No such file" in capsys.readouterr().err
    broken = tmp_path / "broken.json"
    broken.write_text('{"scene": ')
    assert main(["render", "--episode", str(broken), "--out", out]) == 2
    assert "is not JSON" in capsys.readouterr().err
    broken.write_text('{"scene": {"objects": []}}')
    assert main(["render", "--episode", str(broken), "--out", out]) == 2
    assert "with 'scene' and 'task'" in capsys.readouterr().err


def test_generate_with_the_published_height_rules(tmp_path):
    from alphaspace.dataset import load

    out = tmp_path / "published"
    flags = ["--samples", "12", "--encoding", "compact", "--workers", "1", "--heights", "published"]
    assert main(["generate", "--out", str(out), *flags]) == 0
    rows = [row for split in load(out).values() for row in split]
    assert rows and all(row["solution"][1][2] == 0 for row in rows)  # the published grasp is at Z 0
