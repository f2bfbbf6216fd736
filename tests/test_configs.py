"""The configuration files at the repository root parse and say what the code does."""

import draccus

from cgtl_lr.paths import config_root
from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.sim.config import SceneConfig


def test_default_scene_file_matches_the_code_defaults():
    parsed = draccus.parse(config_class=SceneConfig,
                           config_path=str(config_root() / "recorders" / "scenes" / "default.yaml"),
                           args=[])
    assert parsed == SceneConfig()


def test_recording_configs_parse():
    for name in ("demo", "sim_seen", "sim_unseen"):
        cfg = draccus.parse(config_class=RecordConfig,
                            config_path=str(config_root() / "recorders" / f"{name}.yaml"), args=[])
        cfg.validate()
        assert cfg.dataset.repo_id.startswith("local/")
    cfg = draccus.parse(config_class=RecordConfig, args=["--scene.objects=unseen", "--workers=2",
                                                         "--policy.type=random", "--resume=true"])
    assert cfg.scene.objects == "unseen" and cfg.workers == 2 and cfg.resume
