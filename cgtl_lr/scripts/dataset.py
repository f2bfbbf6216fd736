"""cgtl-dataset: check, publish, fetch and look at grasp-throw datasets.

    cgtl-dataset validate --repo-id REPO [--root DIR] [--no-data]
    cgtl-dataset push --repo-id REPO --root DIR [--branch B] [--tag T] [--private] [--token TOK]
    cgtl-dataset pull --repo-id REPO --root DIR [--revision REV] [--token TOK]
    cgtl-dataset show --repo-id REPO --root DIR [--index I] [--output FILE.png]
    cgtl-dataset info --repo-id REPO [--root DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cgtl_lr  # noqa: F401
from cgtl_lr.scripts._exit import exit_now


def _default_root(repo_id: str, root: str | None) -> Path:
    if root:
        return Path(root)
    from lerobot.utils.constants import HF_LEROBOT_HOME

    local = Path("outputs") / "datasets" / repo_id
    return local if local.exists() else Path(HF_LEROBOT_HOME) / repo_id


def cmd_validate(args) -> int:
    from cgtl_lr.datasets.validate import summary_line, validate_dataset

    root = _default_root(args.repo_id, args.root)
    problems = [*validate_dataset(root, check_data=not args.no_data), *unfinished_recording(root)]
    if problems:
        print(f"{args.repo_id} at {root}: {len(problems)} problem(s) with the grasp-throw contract")
        for p in problems:
            print(f"  - {p}")
        return 1
    print(f"{args.repo_id} at {root}: valid ({summary_line(root)})")
    return 0


def unfinished_recording(root: Path) -> list[str]:
    """A finding when a recording into `root` stopped (or is still running) before it finished."""
    from cgtl_lr.recorders.journal import Journal

    journal = Journal(root)
    if not journal.exists():
        return []
    pending = len(list(journal.path.glob("episode-*.npz")))
    return [f"recording: expected a finished recording; found one that was killed (or is still "
            f"running): its journal {journal.path} holds {pending} finished episode(s) not yet in "
            f"the dataset. Rerun the same cgtl-record command with --resume=true to repair it"]


def cmd_push(args) -> int:
    from cgtl_lr.datasets.hub import HubError, push

    try:
        result = push(args.repo_id, _default_root(args.repo_id, args.root), branch=args.branch,
                      tag=args.tag, private=args.private, token=args.token)
    except HubError as exc:
        print(f"cgtl-dataset push: {exc}", file=sys.stderr)
        return 1
    print(f"pushed {result.repo_id} to branch {result.branch} at {result.revision[:12]} "
          f"(tags: {', '.join(result.tags)})")
    return 0


def cmd_pull(args) -> int:
    from cgtl_lr.datasets.hub import DEFAULT_BRANCH, HubError, pull
    from cgtl_lr.datasets.validate import summary_line

    if not args.root:
        print("cgtl-dataset pull: --root is required (a new folder to download into)",
              file=sys.stderr)
        return 2
    try:
        root = pull(args.repo_id, args.root, revision=args.revision, token=args.token)
    except HubError as exc:
        print(f"cgtl-dataset pull: {exc}", file=sys.stderr)
        return 1
    print(f"pulled {args.repo_id}@{args.revision or DEFAULT_BRANCH} into {root} "
          f"({summary_line(root)})")
    return 0


def cmd_show(args) -> int:
    from cgtl_lr.datasets.show import default_output, render_attempt

    root = _default_root(args.repo_id, args.root)
    if not (root / "meta" / "info.json").is_file():
        print(f"cgtl-dataset show: --root: expected a LeRobotDataset folder (with meta/info.json), "
              f"got {root}", file=sys.stderr)
        return 2
    output = args.output or default_output(args.repo_id, args.index)
    try:
        out = render_attempt(root, args.index, output, repo_id=args.repo_id)
    except IndexError as exc:
        print(f"cgtl-dataset show: --index: {exc}", file=sys.stderr)
        return 2
    print(f"attempt {args.index} drawn to {out}")
    return 0


def cmd_info(args) -> int:
    from cgtl_lr.datasets.validate import summary_line
    from cgtl_lr.datasets.card import dataset_statistics

    root = _default_root(args.repo_id, args.root)
    stats = dataset_statistics(root)
    print(f"{args.repo_id} at {root}: {summary_line(root)}")
    print(f"grasp success {100 * stats['grasp_success_rate']:.1f} %, throws into the target "
          f"{100 * stats['throw_success_rate']:.1f} % of throws, {stats['invalid']} invalid attempts")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cgtl-dataset", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    def add(name, func, help_):
        p = sub.add_parser(name, help=help_)
        p.add_argument("--repo-id", required=True, help="namespace/name")
        p.add_argument("--root", default=None, help="local dataset folder")
        p.set_defaults(func=func)
        return p

    p = add("validate", cmd_validate, "check a dataset against the grasp-throw contract")
    p.add_argument("--no-data", action="store_true", help="check meta/info.json only")
    p = add("push", cmd_push, "publish a dataset to a Hugging Face Hub")
    p.add_argument("--branch", default=None)
    p.add_argument("--tag", default=None, help="a tag of yours, besides lerobot's v3.0")
    p.add_argument("--private", action="store_true")
    p.add_argument("--token", default=None, help="default: HF_TOKEN or your saved login")
    from cgtl_lr.datasets.hub import DEFAULT_BRANCH

    p = add("pull", cmd_pull, "fetch a dataset from a Hugging Face Hub")
    p.add_argument("--revision", default=None,
                   help=f"branch, tag or commit (default: {DEFAULT_BRANCH})")
    p.add_argument("--token", default=None)
    p = add("show", cmd_show, "draw one attempt to a PNG")
    p.add_argument("--index", type=int, default=0, help="attempt index in the dataset")
    p.add_argument("--output", default=None,
                   help="PNG to write (default: outputs/datasets/REPO_views/attempt_INDEX.png)")
    add("info", cmd_info, "episodes, attempts and success rates")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


def entry_point() -> None:
    exit_now(main())


if __name__ == "__main__":
    entry_point()
