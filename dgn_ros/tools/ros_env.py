"""Environment for ROS 2 processes started by dgn_ros tools (launcher, tests, benchmarks).

One place decides the DDS settings: the shipped Fast DDS profile (config/fastdds.xml,
DESIGN.md §3), the RMW implementation, the domain id and the discovery range.
"""

from __future__ import annotations

import os
from pathlib import Path

from dgn_ros.paths import config_dir

PROFILE_ENV_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def default_fastdds_profile() -> Path:
    """The shipped Fast DDS XML profile (32 MiB shared memory + UDPv4)."""
    return config_dir() / "fastdds.xml"


def ros_environment(
    base: dict[str, str] | None = None,
    *,
    domain_id: int | None = None,
    localhost_only: bool | None = None,
    fastdds_profile: str | os.PathLike | None = "default",
) -> dict[str, str]:
    """A copy of ``base`` (default: this process's environment) set up for a ROS graph.

    Args:
        domain_id: ROS_DOMAIN_ID (0-101 is safe everywhere); ``None`` keeps the inherited one.
        localhost_only: True sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (traffic stays on
            loopback); ``None`` keeps the inherited setting.
        fastdds_profile: ``"default"`` uses the shipped profile unless the environment already
            names one; a path uses that file; ``None`` leaves Fast DDS on its built-in settings.
    """
    env = dict(os.environ if base is None else base)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env.setdefault("PYTHONUNBUFFERED", "1")
    if domain_id is not None:
        if not 0 <= int(domain_id) <= 232:
            raise ValueError(f"ROS_DOMAIN_ID must be in 0..232, got {domain_id}")
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    if localhost_only is True:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    elif localhost_only is False:
        env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    if fastdds_profile == "default":
        if not any(env.get(v) for v in PROFILE_ENV_VARS):
            profile = str(default_fastdds_profile())
            for var in PROFILE_ENV_VARS:
                env[var] = profile
    elif fastdds_profile is not None:
        profile = Path(fastdds_profile)
        if not profile.is_file():
            raise FileNotFoundError(f"Fast DDS profile {profile} does not exist")
        for var in PROFILE_ENV_VARS:
            env[var] = str(profile.resolve())
    return env
