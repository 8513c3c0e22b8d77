"""Where the line's steps go: one Sink per output, chosen by config (one registry: SINKS).

history    the per-frame history CSV (thesis Table 4.3), unless `history = ""`
parcels    one row per parcel record, unless `parcels = ""`
dashboard  the live dashboard's feed, where the dashboard runs
A new output (a message broker) is one more module with a Sink and one more line in SINKS.
"""

from __future__ import annotations

import enum
from collections.abc import Callable

from parcelorient.config import Config
from parcelorient.sinks.base import Sink


class SinkKind(enum.Enum):
    HISTORY = "history"
    PARCELS = "parcels"
    DASHBOARD = "dashboard"


def _history(config: Config, dashboard_q) -> Sink | None:
    from parcelorient.sinks.csv import HistoryCsv

    return HistoryCsv(config.history) if config.history is not None else None


def _parcels(config: Config, dashboard_q) -> Sink | None:
    from parcelorient.sinks.csv import ParcelsCsv

    return ParcelsCsv(config.parcels) if config.parcels is not None else None


def _dashboard(config: Config, dashboard_q) -> Sink | None:
    from parcelorient.sinks.dashboard import DashboardSink

    return DashboardSink(dashboard_q, config.angle_types) if dashboard_q is not None else None


SINKS: dict[SinkKind, Callable[[Config, object], Sink | None]] = {
    SinkKind.HISTORY: _history, SinkKind.PARCELS: _parcels, SinkKind.DASHBOARD: _dashboard}


def open_sinks(config: Config, dashboard_q=None) -> list[Sink]:
    """Every sink the config asks for, opened; a file that cannot be used raises HistoryError
    (and closes the sinks opened before it)."""
    sinks: list[Sink] = []
    try:
        for make in SINKS.values():
            sink = make(config, dashboard_q)
            if sink is not None:
                sinks.append(sink)
    except BaseException:
        close_sinks(sinks)
        raise
    return sinks


def close_sinks(sinks: list[Sink]) -> None:
    for sink in sinks:
        sink.close()
