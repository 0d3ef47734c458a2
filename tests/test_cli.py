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


def test_eval_takes_a_few_episodes_and_a_new_folder_per_run(tmp_path, monkeypatch, capsys):
    import json

    monkeypatch.chdir(tmp_path)
    flags = ["eval", "--suite", "standard-900", "--policy", "oracle", "--judge", "kinematic", "--episodes", "6"]
    assert main([*flags, "--workers", "1"]) == 0
    assert main([*flags, "--workers", "1"]) == 0
    runs = sorted((tmp_path / "runs" / "eval").iterdir())
    assert len(runs) == 2 and all(run.name.split("-")[-1] in ("oracle", "2") for run in runs)
    episodes = json.loads((runs[0] / "results.json").read_text())["runs"][0]["episodes"]
    assert len(episodes) == 6 and {e["kind"] for e in episodes} == {"place", "stack", "move"}  # spread over it
    assert main([*flags[:-1], "-1"]) == 2
    assert "--episodes must be 0" in capsys.readouterr().err


def test_eval_fails_when_every_request_fails_the_same_way(tmp_path, capsys):
    """An API that serves another model: every episode is lost to the same 404, and the run says so."""
    import threading
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    class UnknownModel(BaseHTTPRequestHandler):
        def do_POST(self):
            body = b'{"error": {"message": "unknown model \'nope\'", "type": "invalid_request_error"}}'
            self.rfile.read(int(self.headers["Content-Length"]))
            self.send_response(404)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), UnknownModel)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        base = f"http://127.0.0.1:{server.server_address[1]}/v1"
        argv = ["eval", "--suite", "eb-spatial-24", "--policy", "api", "--api-base", base, "--model", "nope"]
        assert main([*argv, "--episodes", "3", "--out", str(tmp_path / "run")]) == 1
    finally:
        server.shutdown()
    error = capsys.readouterr().err
    assert "every episode of eb-spatial-24 failed: api-error: NotFoundError" in error and "unknown model" in error
    assert (tmp_path / "run" / "results.json").is_file()  # the record is still written


def test_scene_writes_a_scene_file_that_plan_and_render_read(tmp_path, capsys):
    import json

    from alphaspace.cli import _read_episode
    from alphaspace.world import Scene

    scene_file, episode_file = tmp_path / "scene.json", tmp_path / "episode.json"
    argv = ["scene", "--out", str(scene_file), "--kind", "stack", "--seed", "3", "--episode-out", str(episode_file)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    scene = Scene.from_json(scene_file.read_text())
    read_scene, task = _read_episode(episode_file)
    assert read_scene == scene and task.kind == "stack" and f"a task for it: {task.instruction}" in printed
    assert main([*argv[:-2], "--spatial"]) == 0  # EB-like: two of each of two shapes
    spatial = Scene.from_json(scene_file.read_text())
    shapes = [o.shape for o in spatial.objects]
    assert len(shapes) == 4 and all(shapes.count(shape) == 2 for shape in shapes)
    assert json.loads(scene_file.read_text())["objects"]


def test_generate_takes_the_generators_own_shares_unless_told(tmp_path):
    from alphaspace.cli import build_parser
    from alphaspace.dataset import GenerateConfig, read_info

    generate = build_parser()._subparsers._group_actions[0].choices["generate"]
    text = generate.format_help()
    for name in ("natural_fraction", "refusal_fraction"):  # the help says the generator's defaults
        assert f"default {getattr(GenerateConfig, name)})" in " ".join(text.split())
    assert main(["generate", "--out", str(tmp_path / "a"), "--samples", "4", "--workers", "1"]) == 0
    config = read_info(tmp_path / "a")["config"]
    assert (config["natural_fraction"], config["refusal_fraction"]) == (0.2, 0.05)
    argv = ["generate", "--out", str(tmp_path / "b"), "--samples", "4", "--workers", "1", "--refusal-fraction", "0"]
    assert main([*argv, "--natural-fraction", "0"]) == 0
    config = read_info(tmp_path / "b")["config"]
    assert (config["natural_fraction"], config["refusal_fraction"]) == (0.0, 0.0)
