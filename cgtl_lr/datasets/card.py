"""A recorded dataset's card (its README.md on the Hub) and its summary statistics."""

from __future__ import annotations

from pathlib import Path

from cgtl_lr.datasets import schema as S


def card_description(spec, extra: str = "") -> str:
    """What a grasp-throw dataset is, then every feature with its unit and meaning."""
    return (
        f"Grasp-and-throw attempts in the cgtl_lr format `{spec.name}` v{spec.version} "
        f"(collaborative grasp-throw learning, CGTL). One episode is one bin session, one frame "
        f"one attempt: grasp an object from the bin with a UR3 and throw it into the target "
        f"compartment of an eight-compartment box out of the arm's reach.\n\n"
        f"Positions are in the robot base frame (metres, z up). Features with source `sim` are "
        f"simulator ground truth that a real robot's dataset leaves out.\n\n{extra}"
        f"{spec.markdown_table()}\n")


def write_dataset_card(root: Path, repo_id: str, extra: str = "") -> Path:
    """README.md in the dataset: what every feature means and its unit (from the spec)."""
    from lerobot.datasets.io_utils import load_info
    from lerobot.datasets.utils import create_lerobot_dataset_card

    spec = S.load_spec()
    card = create_lerobot_dataset_card(
        tags=["cgtl", "grasp-throw", "ur3", "mujoco"], dataset_info=load_info(Path(root)),
        license="apache-2.0", dataset_description=card_description(spec, extra))
    path = Path(root) / "README.md"
    card.save(str(path))
    return path


def dataset_statistics(root: Path) -> dict:
    """Episodes, attempts and success rates of a recorded dataset, from its parquet data."""
    import pandas as pd

    files = sorted((Path(root) / "data").glob("chunk-*/file-*.parquet"))
    columns = [S.GRASP_SUCCESS, S.THROWN, S.THROW_SUCCESS, S.VALID, "episode_index"]
    frame = pd.concat([pd.read_parquet(f, columns=columns) for f in files]) if files else pd.DataFrame(columns=columns)
    valid = frame[frame[S.VALID].astype(bool)] if len(frame) else frame
    throws = int(valid[S.THROWN].astype(bool).sum()) if len(valid) else 0
    return {
        "episodes": int(frame["episode_index"].nunique()) if len(frame) else 0,
        "frames": len(frame),
        "grasp_success_rate": float(valid[S.GRASP_SUCCESS].astype(bool).mean()) if len(valid) else 0.0,
        "throw_success_rate": float(valid[S.THROW_SUCCESS].astype(bool).sum() / throws) if throws else 0.0,
        "invalid": int(len(frame) - len(valid)),
    }
