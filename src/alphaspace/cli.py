"""The ``alphaspace`` command. It only parses arguments and calls the package; each subcommand is one
``add_<name>`` function that registers its parser and the function it runs."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from alphaspace.errors import AlphaSpaceError, SuiteError
from alphaspace.runtime import configure_process

Runner = Callable[[argparse.Namespace], int]


def parse_mix(text: str) -> dict[str, int]:
    """``place=1,stack=2,move=1`` as ``{kind: weight}``."""
    mix = {}
    for part in text.split(","):
        kind, _, count = part.partition("=")
        if not count.strip().isdigit():
            raise argparse.ArgumentTypeError(f"mix entries look like place=100000, got {part!r}")
        mix[kind.strip()] = int(count)
    return mix


def add_generate(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("generate", help="build a dataset of (scene, task, plan) samples")
    parser.add_argument("--out", type=Path, required=True, help="output folder (must not exist unless --overwrite)")
    parser.add_argument("--samples", type=int, default=260_000, help="number of samples (default: 260000)")
    parser.add_argument(
        "--mix",
        type=parse_mix,
        default="place=100000,stack=120000,move=40000",
        help="task proportions (default: the paper's place=100000,stack=120000,move=40000)",
    )
    parser.add_argument("--unique-fraction", type=float, default=0.2, help="share of uniqueness-variant scenes")
    parser.add_argument(
        "--spatial-fraction", type=float, default=0.2, help="share of scenes built like EB-Manipulation's spatial ones"
    )
    parser.add_argument(
        "--relative-fraction", type=float, default=0.25, help="chance an ordinary scene's objects are named relatively"
    )
    parser.add_argument(
        "--sequence-fraction",
        type=float,
        default=0.25,
        help="share of stack samples worded 'Stack A and B in sequence' (EB-Manipulation's; the base first)",
    )
    parser.add_argument(
        "--nonce-fraction",
        type=float,
        default=0.25,
        help="share of samples whose frame's verbs are made-up words ('Blick the cube onto the star')",
    )
    parser.add_argument(
        "--natural-fraction",
        type=float,
        help="share of samples worded as people write them ('place green star into the container on the left'; "
        "default 0.2)",
    )
    parser.add_argument(
        "--refusal-fraction",
        type=float,
        help="share of requests that cannot be done, answered with a refusal (default 0.05)",
    )
    parser.add_argument(
        "--recovery-fraction",
        type=float,
        help="share of samples that are recovery conversations: the plan, the feedback and scene after it went "
        "wrong under a disturbance, and the plan from there (default 0)",
    )
    parser.add_argument("--encoding", choices=("desk", "compact"), default="desk")
    parser.add_argument("--profile", choices=("paper", "default", "hard"), default="default")
    parser.add_argument(
        "--heights",
        choices=("oracle", "published"),
        default="oracle",
        help="the plans' heights: ours, or the published generator's rules (objects carried too low, grasps at Z 0)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    parser.add_argument("--shard-size", type=int, default=10_000, help="samples per shard")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    parser.add_argument("--push-to-hub", metavar="REPO", help="also upload to the Hugging Face Hub as REPO")

    def run(args: argparse.Namespace) -> int:
        from alphaspace.dataset import GenerateConfig, generate, push_to_hub

        config = GenerateConfig(
            samples=args.samples,
            mix=args.mix if isinstance(args.mix, dict) else parse_mix(args.mix),
            unique_fraction=args.unique_fraction,
            spatial_fraction=args.spatial_fraction,
            relative_fraction=args.relative_fraction,
            sequence_fraction=args.sequence_fraction,
            nonce_fraction=args.nonce_fraction,
            encoding=args.encoding,
            profile=args.profile,
            seed=args.seed,
            shard_size=args.shard_size,
            heights=args.heights,
            **{
                name: getattr(args, name)
                for name in ("natural_fraction", "refusal_fraction", "recovery_fraction")
                if getattr(args, name) is not None  # else the generator's own default
            },
        )
        summary = generate(config, args.out, workers=args.workers or None, overwrite=args.overwrite)
        print(summary.describe())
        if args.push_to_hub:
            push_to_hub(args.out, args.push_to_hub)
        return 0

    parser.set_defaults(run=run)


def add_validate(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("validate", help="check a dataset (ours or the published format) row by row")
    parser.add_argument("path", type=Path, help="our dataset folder, or a published-format JSON/JSONL/Parquet file")
    parser.add_argument("--limit", type=int, default=None, help="check at most this many rows")
    parser.add_argument("--show", type=int, default=5, help="examples to print per violation kind")
    parser.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")

    def run(args: argparse.Namespace) -> int:
        from alphaspace.validate import validate_path

        report = validate_path(args.path, limit=args.limit, workers=args.workers or None)
        print(report.describe(examples=args.show))
        return 0 if report.ok else 1

    parser.set_defaults(run=run)


def add_demo(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("demo", help="the main job on this CPU: generate, train tiny, evaluate in physics")
    parser.add_argument("--out", type=Path, default=Path("demo-output"), help="run folder (default: demo-output)")
    parser.add_argument(
        "--samples",
        type=int,
        help="compact samples to generate (default: 84,000; 1%% each go to validation and test)",
    )
    parser.add_argument("--train-steps", type=int, help="training steps (default: the config's, 2100)")
    parser.add_argument(
        "--train-minutes",
        type=float,
        help="a wall-clock training budget instead of the config's step budget (2,100 steps: about 15 min on 2 cores)",
    )
    parser.add_argument("--config", type=Path, help="training config (default: configs/cpu-tiny.yaml)")
    parser.add_argument(
        "--episodes", type=int, default=0, help="evaluate only N episodes of each suite, spread evenly over it"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")

    def run(args: argparse.Namespace) -> int:
        from alphaspace.demo import DemoSettings, run_demo

        settings = DemoSettings(
            samples=args.samples or DemoSettings.samples,
            train_steps=args.train_steps,
            train_minutes=args.train_minutes,
            config=args.config,
            episode_limit=args.episodes,
            workers=args.workers or None,
            seed=args.seed,
        )
        return run_demo(args.out, settings)

    parser.set_defaults(run=run)


def add_train(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("train", help="supervised fine-tuning (TRL SFTTrainer) from a YAML config")
    parser.add_argument("--config", type=Path, required=True, help="a YAML file, e.g. configs/cpu-tiny.yaml")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="config overrides, e.g. learning_rate=3e-4")
    parser.add_argument("--resume", action="store_true", help="continue from the output folder's last checkpoint")
    parser.add_argument("--max-minutes", type=float, help="time budget; the learning rate follows it")
    parser.add_argument("--train-on-prompt", action="store_true", help="loss on the prompt too (the published setup)")
    parser.add_argument("--output-dir", help="run folder (default: the config's output_dir)")
    parser.add_argument("--dataset", help="dataset folder (default: the config's dataset)")

    def run(args: argparse.Namespace) -> int:
        from alphaspace.train.config import load_config
        from alphaspace.train.sft import train

        overrides = list(args.overrides)
        flags = {"max_minutes": args.max_minutes, "output_dir": args.output_dir, "dataset": args.dataset}
        for key, value in flags.items():
            if value is not None:
                overrides.append(f"{key}={value}")
        if args.train_on_prompt:
            overrides.append("train_on_prompt=true")
        print(train(load_config(args.config, overrides), resume=args.resume).describe())
        return 0

    parser.set_defaults(run=run)


SMOKE_OVERRIDES = [
    "max_steps=2",
    "max_train_samples=16",
    "num_generations=2",
    "per_device_train_batch_size=4",
    "max_completion_length=1000",
    "reward_workers=0",
    "physics_fraction=0",
    "save_steps=1000",
]


def add_rl(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "rl", help="GRPO (TRL) from an SFT checkpoint, rewarded by the kinematic and physics judges"
    )
    parser.add_argument("--config", type=Path, required=True, help="a YAML file, e.g. configs/cpu-tiny-grpo.yaml")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="config overrides, e.g. learning_rate=1e-5")
    parser.add_argument("--resume", action="store_true", help="continue from the output folder's last checkpoint")
    parser.add_argument("--smoke", action="store_true", help="2 steps on 16 prompts, scored in process (CI)")
    parser.add_argument("--checkpoint", help="the SFT checkpoint (default: the config's)")
    parser.add_argument("--dataset", help="dataset folder for the prompts (default: the config's)")
    parser.add_argument("--output-dir", help="run folder (default: the config's output_dir)")

    def run(args: argparse.Namespace) -> int:
        from alphaspace.train.config import RLConfig, load_config
        from alphaspace.train.rl import train_rl

        overrides = (SMOKE_OVERRIDES if args.smoke else []) + list(args.overrides)
        flags = {"checkpoint": args.checkpoint, "dataset": args.dataset, "output_dir": args.output_dir}
        overrides += [f"{key}={value}" for key, value in flags.items() if value is not None]
        print(train_rl(load_config(args.config, overrides, cls=RLConfig), resume=args.resume).describe())
        return 0

    parser.set_defaults(run=run)


def add_rejection(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "rejection",
        help="rejection sampling: best-of-N answers of a checkpoint, judged, written as a dataset to fine-tune on",
    )
    parser.add_argument("--config", type=Path, required=True, help="a GRPO config: its sampler, judges and prompts")
    parser.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="config overrides, e.g. num_generations=8")
    parser.add_argument("--out", type=Path, required=True, help="the dataset folder to write")
    parser.add_argument("--keep", type=int, default=1, help="successful answers kept per prompt, best first")
    parser.add_argument("--minutes", type=float, default=0.0, help="stop sampling after this many minutes (0: none)")
    parser.add_argument("--checkpoint", help="the SFT checkpoint (default: the config's)")
    parser.add_argument("--dataset", help="dataset folder for the prompts (default: the config's)")
    parser.add_argument("--overwrite", action="store_true", help="replace --out if it exists")

    def run(args: argparse.Namespace) -> int:
        from alphaspace.train.config import RLConfig, load_config
        from alphaspace.train.rejection import rejection_sample

        overrides = list(args.overrides)
        flags = {"checkpoint": args.checkpoint, "dataset": args.dataset}
        overrides += [f"{key}={value}" for key, value in flags.items() if value is not None]
        config = load_config(args.config, overrides, cls=RLConfig)
        print(rejection_sample(config, args.out, args.keep, args.minutes, args.overwrite).describe())
        return 0

    parser.set_defaults(run=run)


def add_scene(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "scene", help="sample a scene (and a task for it) and write it as JSON, for plan, render and the API"
    )
    parser.add_argument("--out", type=Path, required=True, help="the scene JSON file to write (Scene.to_json)")
    from alphaspace.tasks.kinds import task_kinds

    parser.add_argument("--kind", choices=task_kinds(), default="place", help="the task kind to sample")
    parser.add_argument("--profile", choices=("paper", "default", "hard"), default="default")
    parser.add_argument(
        "--spatial", action="store_true", help="built like EB-Manipulation's spatial scenes, named by position"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampled scene")
    parser.add_argument("--episode-out", type=Path, help="also write {'scene', 'task'} for render --episode")

    def run(args: argparse.Namespace) -> int:
        import json
        import random

        from alphaspace.tasks import sample_episode, sample_spatial_episode
        from alphaspace.world import get_profile

        rng, profile = random.Random(args.seed), get_profile(args.profile)
        if args.spatial:
            scene, task = sample_spatial_episode(rng, args.kind, profile, eb_wording=True)
        else:
            scene, task = sample_episode(rng, args.kind, profile)
        _write_text(args.out, scene.to_json())
        if args.episode_out:
            _write_text(args.episode_out, json.dumps({"scene": scene.to_dict(), "task": task.to_dict()}))
        for obj in scene.objects:
            print(f"  {obj.color} {obj.shape} at x {obj.x}, y {obj.y}, height {obj.height}")
        print(f"a task for it: {task.instruction}")
        print(f"wrote {args.out}" + (f" and {args.episode_out}" if args.episode_out else ""))
        return 0

    parser.set_defaults(run=run)


def _write_text(path: Path, text: str) -> None:
    """``text`` into ``path`` atomically: a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.partial")
    temporary.write_text(text)
    temporary.replace(path)


REFUSED_EXIT = 3  # alphaspace plan's exit status when the model refuses the request


def add_plan(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "plan",
        help="plan one task with a trained checkpoint; prints the reasoning and the plan, or the refusal "
        f"(exit {REFUSED_EXIT}) of a request that cannot be done",
    )
    parser.add_argument("--checkpoint", type=Path, required=True, help="a run folder written by alphaspace train")
    parser.add_argument("--scene", type=Path, required=True, help="a scene JSON file (Scene.to_json)")
    parser.add_argument(
        "--instruction", required=True, help='any wording, e.g. "Could you put the left cube on the red star?"'
    )
    parser.add_argument("--unconstrained", action="store_true", help="decode without the answer grammar")
    parser.add_argument(
        "--ungrounded", action="store_true", help="the grammar only: do not tie the reasoning and steps to the scene"
    )
    parser.add_argument("--raw", action="store_true", help="also print the model's raw answer text")
    parser.add_argument(
        "--free-unsupported",
        action="store_true",
        help="model: let it refuse a request it could plan as unsupported (else only where nothing can be quoted)",
    )

    def run(args: argparse.Namespace) -> int:
        from alphaspace.errors import SceneError
        from alphaspace.policies import ModelPolicy
        from alphaspace.tasks.language import plan_warnings
        from alphaspace.tasks.refusals import refusal_message
        from alphaspace.tokens import parse_reply, picked_object
        from alphaspace.world import Refusal, Scene

        if not args.scene.is_file():
            raise SceneError(f"scene file {args.scene} does not exist")
        scene = Scene.from_json(args.scene.read_text())
        policy = ModelPolicy(
            args.checkpoint,
            constrained=not args.unconstrained,
            grounded=not args.ungrounded,
            free_unsupported=args.free_unsupported,
        )
        answer = policy.answer_batch([(scene, args.instruction)])[0]  # any wording: the model reads it
        if args.raw:
            print(answer, end="\n\n")
        plan = parse_reply(answer)
        if isinstance(plan, Refusal):
            print(f"Reasoning:\n{plan.reasoning}\n\nRefused ({plan.reason}): {refusal_message(plan, args.instruction)}")
            return REFUSED_EXIT
        print("Reasoning:\n" + plan.reasoning + "\n\nPlan (fine x, y, z, roll, pitch, yaw, gripper):")
        for number, action in enumerate(plan.actions, 1):
            print(f"  {number}. {action.to_list()}")
        for warning in plan_warnings(scene, args.instruction, picked_object(scene, plan)):
            print(f"warning: {warning}", file=sys.stderr)
        return 0

    parser.set_defaults(run=run)


def add_eval(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("eval", help="evaluate a policy on fixed suites in the simulator")
    parser.add_argument("--suite", action="append", required=True, help="suite name or JSONL path (repeatable)")
    parser.add_argument("--policy", choices=("oracle", "random", "model", "api"), required=True)
    parser.add_argument("--checkpoint", type=Path, help="model checkpoint folder (--policy model)")
    parser.add_argument("--unconstrained", action="store_true", help="model: decode without the answer grammar")
    parser.add_argument("--ungrounded", action="store_true", help="model: the grammar only, not tied to each scene")
    parser.add_argument(
        "--free-unsupported",
        action="store_true",
        help="model: let it refuse a request it could plan as unsupported (else only where nothing can be quoted)",
    )
    parser.add_argument("--model", help="model name at the API (--policy api)")
    parser.add_argument("--api-base", help="OpenAI-compatible base URL, e.g. http://localhost:8000/v1")
    parser.add_argument("--api-key-env", default="OPENAI_API_KEY", help="environment variable holding the key")
    parser.add_argument("--encoding", choices=("desk", "compact"), default="desk", help="api: prompt encoding")
    parser.add_argument("--timeout", type=float, default=60.0, help="api: seconds per request")
    parser.add_argument(
        "--prompt-style",
        choices=("chat", "model"),
        default="chat",
        help="api: 'chat' adds output-format instructions for general chat models; 'model' sends the prompt "
        "exactly as --policy model builds it (for alphaspace serve or vllm serve of a checkpoint)",
    )
    parser.add_argument("--api-concurrency", type=int, default=1, help="api: requests in flight at once")
    parser.add_argument("--judge", choices=("physics", "kinematic"), default="physics")
    parser.add_argument("--workers", type=int, default=0, help="simulation processes (default: all cores)")
    parser.add_argument(
        "--episodes", type=int, default=0, help="evaluate only N episodes of each suite, spread evenly over it"
    )
    parser.add_argument(
        "--out", type=Path, help="folder for results.json and report.md (default: a new runs/eval/<time>-<policy>)"
    )
    parser.add_argument(
        "--closed-loop",
        action="store_true",
        help="EB-Manipulation's closed loop: run each plan step by step, give feedback, observe and plan again "
        "(up to 15 actions); in this process",
    )
    parser.add_argument(
        "--single-turn",
        action="store_true",
        help="with --closed-loop: ask a model each later turn as a first turn, from the observed scene alone "
        "(default: the last exchange and a follow-up turn with the feedback and the observed scene)",
    )
    loop = parser.add_argument_group(
        "disturbances",
        "any of these replaces every episode's disturbances (a suite's own, disturbed-300's); a rate not given is 0",
    )
    rate = {"type": float, "metavar": "RATE"}
    loop.add_argument("--slip", **rate, help="grasp slip: the held object falls before the carry")
    loop.add_argument("--nudge", **rate, help="the source moves 2-4 cm before the first step")
    loop.add_argument("--moving-target", **rate, help="the target moves 5-25 cm as the carry starts")
    loop.add_argument(
        "--no-path", **rate, help="no path for the carry: it does not run, and the source stays in the gripper"
    )
    loop.add_argument("--observation-noise", **rate, help="the positions the policy is shown jittered by 1 unit")
    loop.add_argument(
        "--disturbance-seed", type=int, metavar="N", help="draw other episodes disturbed (0: the suite's draws)"
    )

    def run(args: argparse.Namespace) -> int:
        from alphaspace.evaluation.runner import (
            evaluate,
            make_policy,
            markdown_table,
            new_run_folder,
            shared_request_error,
            write_results,
        )
        from alphaspace.evaluation.suites import load_suite

        if args.episodes < 0:
            raise SuiteError(f"--episodes must be 0 (every episode) or more, got {args.episodes}")
        suites = [load_suite(name, args.episodes) for name in args.suite]
        policy = make_policy(
            args.policy,
            checkpoint=args.checkpoint,
            model=args.model,
            api_base=args.api_base,
            api_key_env=args.api_key_env,
            encoding=args.encoding,
            timeout=args.timeout,
            constrained=not args.unconstrained,
            grounded=not args.ungrounded,
            prompt_style=args.prompt_style,
            concurrency=args.api_concurrency,
            free_unsupported=args.free_unsupported,
        )
        disturbances = _disturbances(args)
        results = [
            evaluate(
                suite,
                policy,
                args.judge,
                workers=args.workers or None,
                closed_loop=args.closed_loop,
                disturbances=disturbances,
                disturbance_seed=args.disturbance_seed,
                chat=not args.single_turn,
            )
            for suite in suites
        ]
        path = write_results(results, args.out or new_run_folder(Path("runs/eval"), args.policy))
        print(markdown_table(results))
        for suite in suites:
            for error in suite.errors:
                print(f"lost: {error}")
        print(f"wrote {path} and {path.with_name('report.md')}")
        failed = [(result.suite, shared_request_error(result)) for result in results]
        for suite_name, reason in failed:
            if reason:
                print(f"alphaspace eval: error: every episode of {suite_name} failed: {reason}", file=sys.stderr)
        return 1 if any(reason for _, reason in failed) else 0

    parser.set_defaults(run=run)


def _disturbances(args: argparse.Namespace) -> Any:
    """The disturbances ``eval``'s options give (None: none given, each suite's own)."""
    rates = {
        "slip": args.slip,
        "nudge": args.nudge,
        "moving_target": args.moving_target,
        "no_path": args.no_path,
        "noise": args.observation_noise,
    }
    if all(rate is None for rate in rates.values()):
        return None
    from alphaspace.judging.disturbances import Disturbances

    given = {name: rate for name, rate in rates.items() if rate is not None}
    return Disturbances(**given)


def add_serve(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "serve", help="serve a checkpoint over HTTP: OpenAI-compatible chat, /v1/plan, EB-Manipulation, /robot/task"
    )
    parser.add_argument("--checkpoint", type=Path, required=True, help="a run folder written by alphaspace train")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default: loopback only)")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--api-key-env", help="environment variable holding the key every request must send")
    parser.add_argument("--model-name", help="the model id clients ask for (default: the checkpoint's folder name)")
    parser.add_argument("--max-batch", type=int, default=32, help="requests decoded together at most")
    parser.add_argument(
        "--max-wait-ms", type=float, default=50.0, help="how long a first request waits at most for others on their way"
    )
    parser.add_argument("--max-queue", type=int, default=256, help="requests waiting or decoding at most (then 503)")
    parser.add_argument("--max-new-tokens", type=int, default=1536, help="the answer's token limit")
    parser.add_argument("--threads", type=int, help="torch threads for decoding (default: torch's)")
    parser.add_argument("--ungrounded", action="store_true", help="the grammar only: do not tie answers to the scene")
    parser.add_argument(
        "--free-unsupported",
        action="store_true",
        help="model: let it refuse a request it could plan as unsupported (else only where nothing can be quoted)",
    )
    parser.add_argument(
        "--vllm-base", help="decode with a vLLM server at this base URL (e.g. http://127.0.0.1:8001/v1) instead of here"
    )
    parser.add_argument("--vllm-model", help="the model id at the vLLM server (default: the checkpoint's folder name)")

    def run(args: argparse.Namespace) -> int:
        import os

        import uvicorn

        from alphaspace.errors import ConfigError
        from alphaspace.policies import ModelPolicy
        from alphaspace.serve import ServeSettings, create_app

        key = None
        if args.api_key_env:
            key = os.environ.get(args.api_key_env)
            if not key:
                raise ConfigError(f"--api-key-env {args.api_key_env}: that environment variable is not set")
        policy = engine = None
        if args.vllm_base:
            from alphaspace.serve.engines import VLLMEngine

            engine = VLLMEngine(args.checkpoint, args.vllm_base, args.vllm_model, max_new_tokens=args.max_new_tokens)
        else:
            policy = ModelPolicy(
                args.checkpoint,
                max_new_tokens=args.max_new_tokens,
                threads=args.threads,
                grounded=not args.ungrounded,
                free_unsupported=args.free_unsupported,
            )
        settings = ServeSettings(
            model_name=args.model_name or Path(args.checkpoint).resolve().name,
            max_batch=args.max_batch,
            max_wait_ms=args.max_wait_ms,
            max_queue=args.max_queue,
            api_key=key,
        )
        app = create_app(policy, settings, engine)
        print(f"serving {settings.model_name!r} on http://{args.host}:{args.port}/v1", flush=True)
        uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
        return 0

    parser.set_defaults(run=run)


def add_render(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "render", help="draw a scene (PNG) or an executed plan (GIF) with the simulated Panda, headless"
    )
    parser.add_argument("--out", type=Path, required=True, help="a .png (scene) or, with --plan, a .gif (episode)")
    parser.add_argument("--episode", type=Path, help="JSON file with {'scene': ..., 'task': ...} (default: sample one)")
    from alphaspace.tasks.kinds import task_kinds

    parser.add_argument("--kind", choices=task_kinds(), default="place", help="task kind to sample")
    parser.add_argument("--profile", choices=("paper", "default"), default="default")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampled scene")
    parser.add_argument(
        "--plan", choices=("oracle", "published"), help="execute this plan and write its animation (needs .gif)"
    )
    parser.add_argument(
        "--disturb",
        nargs="+",
        choices=("slip", "nudge", "moving-target", "no-path"),
        help="with --plan oracle: run the episode in the closed loop with these disturbances firing, and draw "
        "every turn (a slip and the replan that recovers from it)",
    )
    parser.add_argument("--camera", choices=("front", "top"), default="front")
    parser.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels (default: 640x480)")
    parser.add_argument("--fps", type=int, default=10, help="frames per simulated second in a GIF")

    def run(args: argparse.Namespace) -> int:
        import random

        from alphaspace.planner import plan, published_plan
        from alphaspace.sim.render import render_episode, render_scene
        from alphaspace.tasks import sample_episode
        from alphaspace.world import get_profile

        width, _, height = args.size.partition("x")
        if not (width.isdigit() and height.isdigit()):
            raise SystemExit(f"alphaspace render: --size looks like 640x480, got {args.size!r}")
        if args.episode:
            scene, task = _read_episode(args.episode)
        else:
            scene, task = sample_episode(random.Random(args.seed), args.kind, get_profile(args.profile))
        print(f"task: {task.instruction or task.kind}")
        if args.plan is None:
            render_scene(scene, args.out, args.camera, int(width), int(height))
            print(f"wrote {args.out}")
            return 0
        if args.disturb:
            from alphaspace.evaluation.closed_loop import render_closed_loop
            from alphaspace.policies import OraclePolicy

            if args.plan != "oracle" or Path(args.out).suffix.lower() != ".gif":
                raise SystemExit("alphaspace render: --disturb needs --plan oracle and a .gif --out")
            fires = list(args.disturb)
            record = render_closed_loop(
                scene, task, OraclePolicy(), fires, args.out, args.seed, args.camera, int(width), int(height), args.fps
            )
            print("\n".join(record["disturbance_notes"]))
            print(f"{'success' if record['success'] else 'failure'} after {record['replans']} replan(s), "
                  f"{record['steps']} steps: {record['reason']}")  # fmt: skip
            print(f"wrote {args.out}")
            return 0
        chosen = plan(scene, task) if args.plan == "oracle" else published_plan(scene, task, random.Random(args.seed))
        outcome = render_episode(scene, task, chosen, args.out, args.camera, int(width), int(height), args.fps)
        print(outcome.describe())
        print(f"wrote {args.out}")
        return 0

    parser.set_defaults(run=run)


def _read_episode(path: Path) -> tuple[Any, Any]:
    """The (scene, task) of an episode file ``{"scene": ..., "task": ...}``, or a ``TaskError`` that
    names the file and what is wrong with it."""
    import json

    from alphaspace.errors import TaskError
    from alphaspace.tasks import Task
    from alphaspace.world import Scene

    try:
        data = json.loads(path.read_text())
    except OSError as error:
        raise TaskError(f"--episode {path}: {error.strerror or error}") from None
    except ValueError as error:
        raise TaskError(f"--episode {path} is not JSON: {error}") from None
    if not isinstance(data, dict) or "scene" not in data or "task" not in data:
        raise TaskError(f"--episode {path} must hold an object with 'scene' and 'task'")
    try:
        scene, task = Scene.from_dict(data["scene"]), Task.from_dict(data["task"])
    except (KeyError, TypeError) as error:
        raise TaskError(f"--episode {path}: malformed scene or task ({type(error).__name__}: {error})") from None
    task.check(scene)
    return scene, task


COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    add_generate,
    add_validate,
    add_demo,
    add_train,
    add_rl,
    add_rejection,
    add_scene,
    add_plan,
    add_eval,
    add_serve,
    add_render,
]


def build_parser() -> argparse.ArgumentParser:
    """The ``alphaspace`` command's parser, every subcommand registered (nothing is run)."""
    parser = argparse.ArgumentParser(prog="alphaspace", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    configure_process()  # before torch or mujoco is imported (alphaspace.runtime)
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except AlphaSpaceError as error:
        print(f"alphaspace {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
