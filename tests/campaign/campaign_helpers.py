"""Small campaign files for the tests: every kind of dispersion and disturbance, short flights."""

from __future__ import annotations

from pathlib import Path

from fcstack.campaign.spec import load_campaign

SMALL = """
name = "small"
scenario = "case-b"
duration_s = {duration}
draws = {draws}
seed = 7
batch_size = {batch}

[dispersions]
"vehicle.mass_kg" = {{ dist = "uniform", low = 0.9, high = 1.1, relative = true }}
"vehicle.jxx" = {{ dist = "normal", mean = 1.0, std = 0.1, low = 0.7, relative = true }}
"vehicle.jyy" = {{ dist = "uniform", low = 0.8, high = 1.2, relative = true }}
"vehicle.motor_time_constant_s" = {{ dist = "lognormal", median = 0.0333, sigma = 0.2 }}
"delay.attitude" = {{ dist = "uniform", low = 0.5, high = 1.5, relative = true }}
"delay.rate" = {{ dist = "choice", values = [0.0, 0.02, 0.03] }}
"noise.horizontal_m" = {{ dist = "uniform", low = 0.5, high = 1.5, relative = true }}

[noise]
enabled = true

[[pulse]]
kind = "force_earth"
size = {{ dist = "uniform", low = 0.0, high = 5.0 }}
direction = "sphere"
start_s = {{ dist = "uniform", low = 1.0, high = {p0} }}
duration_s = 1.5

[[pulse]]
kind = "moment_body"
size = {{ dist = "uniform", low = 0.0, high = 0.5 }}
start_s = {{ dist = "uniform", low = 1.0, high = {p1} }}
duration_s = 1.0

[gust]
peak_n = {{ dist = "uniform", low = 0.0, high = 3.0 }}
direction = "horizontal"
start_s = {{ dist = "uniform", low = 0.5, high = {p1} }}
duration_s = {{ dist = "uniform", low = 1.0, high = 3.0 }}
steps = 6

[wind]
speed_m_s = {{ dist = "uniform", low = 0.0, high = 8.0 }}
direction = "horizontal"

[criteria]
max_position_error_m = 8.0
final_window_s = 2.0
final_position_error_m = 10.0
"""


def small_text(duration: float = 4.0, draws: int = 24, batch: int = 6) -> str:
    return SMALL.format(duration=duration, draws=draws, batch=batch, p0=max(1.5, duration * 0.4),
                        p1=max(1.5, duration * 0.8))


def small_file(tmp_path: Path, **kw) -> Path:
    p = tmp_path / "small.toml"
    p.write_text(small_text(**kw))
    return p


def small_spec(**kw):
    return load_campaign(text=small_text(**kw), label="small.toml")
