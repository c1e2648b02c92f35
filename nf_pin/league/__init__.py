"""The league: every controller on every task of a suite (:mod:`nf_pin.league.league`), and its files
(:mod:`nf_pin.league.outputs`: league.md, league.csv, league.png)."""

from nf_pin.league.league import (
    DEFAULT_CONTROLLERS,
    INFORMATION,
    SHIPPED_PRESETS,
    LeaguePoint,
    LeaguePreset,
    LeagueResult,
    LeagueSpec,
    league_preset,
    preset_path,
    run_error,
    run_league,
    summarise,
)
from nf_pin.league.outputs import write_league

__all__ = ["DEFAULT_CONTROLLERS", "INFORMATION", "LeaguePoint", "LeaguePreset", "LeagueResult", "LeagueSpec",
           "SHIPPED_PRESETS", "league_preset", "preset_path", "run_error", "run_league", "summarise", "write_league"]
