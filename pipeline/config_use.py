"""Which config sections each command reads, and a warning for keys a command would ignore (issue #24).

``blend`` used to ignore ``match.ends`` without a word; a user who sets a key expects it to act. Each command
names the sections it reads (:data:`COMMAND_SECTIONS`); a key given in the config file with a value other than
its default, in a section the command does not read, draws a :class:`UnusedConfigWarning` naming the key, its
value, the file and the command. Keys left at their default are not reported, so that ``configs/default.yaml``
(every key, documented) works with every command. ``run`` reads the sections of its ``job.kind`` and ``job``;
the ``job`` section is never reported for the other commands (it names the files their arguments give).
"""

from __future__ import annotations

import warnings
from pathlib import Path

from pydantic import BaseModel

from pipeline.config import Config

__all__ = ["COMMAND_SECTIONS", "UnusedConfigWarning", "unused_keys", "warn_unused_keys"]

#: The sections of event detection (pipeline.jobs.options.clip_events): the foot contacts gate the knee crossings.
_EVENTS = ("landmarks", "events", "contacts")
_PAIR = ("parse", "unroll", *_EVENTS, "correspondence", "match", "export")

#: The config sections each command reads.
COMMAND_SECTIONS: dict[str, tuple[str, ...]] = {
    "inspect": ("parse", "unroll", "landmarks", "export"),
    "landmarks": ("parse", "unroll", *_EVENTS),
    "contacts": ("parse", "landmarks", "contacts"),
    "view": ("parse", "unroll", "landmarks", "events", "contacts", "export"),  # the strips' events, the drawn feet
    "synth": ("export",),
    "retime": _PAIR,
    "batch": _PAIR,
    "blend": (*_PAIR, "blend"),
    "compare": (*_PAIR, "blend"),
    "loop": ("parse", "unroll", *_EVENTS, "loop", "export"),
    "mean": (*_PAIR, "mean"),
}


class UnusedConfigWarning(UserWarning):
    """A config key set in the file that the command does not read."""


def _set_keys(model: BaseModel, prefix: str) -> list[tuple[str, object]]:
    """Dotted keys given explicitly (pydantic's ``model_fields_set``) whose value differs from the default."""
    out: list[tuple[str, object]] = []
    default = type(model)()
    for name in sorted(model.model_fields_set):
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            out += _set_keys(value, f"{prefix}{name}.")
        elif value != getattr(default, name):
            out.append((f"{prefix}{name}", value))
    return out


def unused_keys(cfg: Config, command: str) -> list[tuple[str, object]]:
    """``(dotted key, value)`` of every key set to a non-default value in a section ``command`` does not read."""
    if command == "run":
        sections = (*COMMAND_SECTIONS.get(cfg.job.kind, _PAIR), "job")
    else:
        # The job section names the files, which the other commands take as arguments: the ready-made configs
        # (configs/retime.yaml, blend.yaml) serve `run` and the command alike, so it is never reported.
        sections = (*COMMAND_SECTIONS.get(command, tuple(Config.model_fields)), "job")
    out: list[tuple[str, object]] = []
    for name in Config.model_fields:
        if name not in sections and name in cfg.model_fields_set:
            out += _set_keys(getattr(cfg, name), f"{name}.")
    return out


def warn_unused_keys(cfg: Config, command: str, source: str | Path | None = None) -> list[str]:
    """Warn (:class:`UnusedConfigWarning`) about every key of :func:`unused_keys`; returns their names."""
    keys = unused_keys(cfg, command)
    if keys:
        what = ", ".join(f"{k} = {v!r}" for k, v in keys)
        src = f"{source}: " if source is not None else ""
        warnings.warn(f"{src}{command} does not use {what}: ignored (that section is for "
                      f"{_readers(keys[0][0].split('.')[0])})", UnusedConfigWarning, stacklevel=2)
    return [k for k, _ in keys]


def _readers(section: str) -> str:
    users = [c for c, s in COMMAND_SECTIONS.items() if section in s]
    return ", ".join(users) if users else "run"
