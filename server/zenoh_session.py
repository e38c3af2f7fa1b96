"""Opening a Zenoh session from ZenohEndpoints."""

from __future__ import annotations

from typing import Any

import zenoh

from protocol.transport import ZenohEndpoints


def open_session(endpoints: ZenohEndpoints) -> Any:
    cfg = zenoh.Config()
    for key, value in endpoints.config_items():
        cfg.insert_json5(key, value)
    return zenoh.open(cfg)
