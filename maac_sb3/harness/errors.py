"""The harness's one exception, and the exceptions the CLIs report in one line."""

from __future__ import annotations


class HarnessError(ValueError):
    """A bad flag, env id, YAML key or env kwarg; the message names it and lists what is allowed."""


def user_errors() -> tuple[type[Exception], ...]:
    """The exceptions that mean bad input or a machine's limit, not a bug: the CLIs print their message in one line
    (OSError: a read-only folder, a full disk, a missing file)."""
    from maac_sb3.common.contract import EnvContractError
    from maac_sb3.scripted.base import ParameterError, ScriptedModelError
    from mpe_foraging import ConfigError

    return HarnessError, ConfigError, EnvContractError, ScriptedModelError, ParameterError, OSError
