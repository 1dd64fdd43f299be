"""Command-line options made from config dataclasses (goalgrasp.train.options) and the training
commands built with them (goalgrasp.train.command)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from goalgrasp.models.gnet import GNetConfig
from goalgrasp.models.mnet import MNetConfig
from goalgrasp.train.gnet import GNET_COMMAND, GNetLossConfig, GNetTrainConfig
from goalgrasp.train.loop import TrainConfig
from goalgrasp.train.mnet import MNET_COMMAND, MNetTrainConfig
from goalgrasp.train.options import (
    ConfigOption,
    add_config_options,
    config_from_args,
    field_docs,
    section_options,
)


@dataclass
class Inner:
    """A nested section."""

    size: int = 3
    """Units per layer (100 % of them)."""
    rate: float | None = 0.5  #: a rate, or None
    #: where to look
    kind: Literal["a", "b"] = "a"
    folder: Path = Path("x")
    on: bool = True
    """Use the thing."""
    off: bool = False


@dataclass
class Outer:
    inner: Inner = field(default_factory=Inner)
    other: Inner = field(default_factory=Inner)
    name: str = "n"
    """A name."""


def _parse(options, argv):
    parser = argparse.ArgumentParser()
    add_config_options(parser, Outer, options)
    parser.format_help()  # help strings format (a % in a docstring is escaped)
    return parser, parser.parse_args(argv)


def test_field_docs_read_docstrings_and_comments():
    docs = field_docs(Inner)
    assert docs["size"] == "Units per layer (100 % of them)."
    assert docs["rate"] == "a rate, or None"
    assert docs["kind"] == "where to look"
    assert docs["folder"] == "" and docs["off"] == ""
    assert field_docs(TrainConfig)["lr"] == "Adam learning rate."


def test_options_take_flag_type_default_and_help_from_the_fields():
    options = section_options(Outer, "inner") + (ConfigOption("name"),)
    parser, args = _parse(options, [])
    assert (args.size, args.rate, args.kind, args.folder, args.no_on, args.off, args.name) == (
        3, 0.5, "a", Path("x"), False, False, "n")
    text = parser.format_help()
    assert "Units per layer (100 % of them). (default: 3)" in text
    assert "--no-on" in text and "turn off: use the thing." in text and "--off" in text
    _, args = _parse(options, ["--size", "7", "--rate", "none", "--kind", "b", "--folder", "y",
                               "--no-on", "--off", "--name", "m"])
    config = config_from_args(Outer, options, args)
    assert config.inner == Inner(size=7, rate=None, kind="b", folder=Path("y"), on=False,
                                 off=True)
    assert config.name == "m" and config.other == Inner()
    with pytest.raises(SystemExit):
        _parse(options, ["--kind", "c"])  # a Literal's choices
    with pytest.raises(SystemExit):
        _parse(options, ["--size", "seven"])


def test_an_option_may_keep_an_older_flag_and_set_several_fields():
    options = (ConfigOption("inner.size", flag="--width", also=("other.size",), help="both"),
               *section_options(Outer, "other", {"rate": {"flag": "--other-rate"}},
                                skip=("size", "kind", "folder", "on", "off")))
    _, args = _parse(options, ["--width", "9", "--other-rate", "0.25"])
    config = config_from_args(Outer, options, args)
    assert config.inner.size == config.other.size == 9 and config.other.rate == 0.25
    assert config.inner.rate == 0.5


@pytest.mark.parametrize("call, message", [
    (lambda: _parse((ConfigOption("inner.width"),), []), r"Outer has no field 'inner.width'"),
    (lambda: _parse((ConfigOption("name.size"),), []), r"is inside a field that is not a "),
    (lambda: _parse((ConfigOption("inner"),), []), r"cannot make an option of a field of type"),
    (lambda: _parse((ConfigOption("inner.size", also=("inner.rate",)),), []),
     r"differ in type or default"),
    (lambda: section_options(Outer, "name"), r"Outer.name is not a dataclass section"),
    (lambda: section_options(Outer, "inner", {"width": {}}), r"name fields \['width'\]"),
])
def test_bad_option_specs_are_one_line_errors(call, message):
    with pytest.raises(ValueError, match=message) as err:
        call()
    assert "\n" not in str(err.value)


OLD_FLAGS = ["--data", "--out", "--features", "--gso-dir", "--epochs", "--batch-size", "--lr",
             "--patience", "--max-steps", "--seed", "--threads", "--device", "--no-resume",
             "--quiet", "--width", "--blocks", "--dropout"]


def test_the_training_commands_keep_their_flags_and_defaults():
    gnet = GNET_COMMAND.build_parser()
    mnet = MNET_COMMAND.build_parser()
    for flag in OLD_FLAGS + ["--kl"]:
        assert flag in gnet.format_help(), flag
    for flag in OLD_FLAGS + ["--frame-width", "--future-frames", "--stride", "--no-goal-body"]:
        assert flag in mnet.format_help(), flag
    base = ["--data", "d", "--out", "o"]
    assert GNET_COMMAND.config_from_args(gnet.parse_args(base)) == GNetTrainConfig()
    assert MNET_COMMAND.config_from_args(mnet.parse_args(base)) == MNetTrainConfig()
    args = gnet.parse_args(base + ["--epochs", "3", "--batch-size", "7", "--lr", "0.01",
                                   "--patience", "2", "--max-steps", "5", "--seed", "4",
                                   "--quiet", "--device", "cpu", "--width", "32", "--blocks",
                                   "3", "--dropout", "0.2", "--kl", "0.1"])
    assert GNET_COMMAND.config_from_args(args) == GNetTrainConfig(
        model=GNetConfig(width=32, enc_blocks=3, dec_blocks=3, dropout=0.2),
        loss=GNetLossConfig(kl=0.1),
        train=TrainConfig(epochs=3, batch_size=7, lr=0.01, early_stop_patience=2,
                          max_steps_per_epoch=5, seed=4, progress=False), device="cpu")
    assert (args.quiet, args.patience, args.max_steps, args.threads, args.no_resume) == (
        True, 2, 5, None, False)
    args = mnet.parse_args(base + ["--future-frames", "5", "--frame-width", "16", "--stride",
                                   "2", "--no-goal-body", "--grad-clip", "none"])
    config = MNET_COMMAND.config_from_args(args)
    assert config.model == MNetConfig(future_frames=5, frame_width=16)
    assert (config.features.stride, config.features.goal_body) == (2, False)
    assert config.train.grad_clip is None
    with pytest.raises(SystemExit):
        mnet.parse_args(base + ["--future-frames", "4"])
