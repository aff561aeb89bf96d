"""The start-up warning when Linux caps the Fast DDS profile's send buffer."""

from __future__ import annotations

from pathlib import Path

from riskaware_nav.nodes._main import send_buffer_problem

ROOT = Path(__file__).resolve().parents[2]


def _wmem(tmp_path: Path, value: int) -> Path:
    path = tmp_path / 'wmem_max'
    path.write_text(f'{value}\n')
    return path


def test_a_cap_below_the_shipped_profile_s_buffer_is_one_line_naming_the_sysctl(
    tmp_path: Path,
) -> None:
    profile = str(ROOT / 'config' / 'fastdds_large_data.xml')
    problem = send_buffer_problem(profile, _wmem(tmp_path, 212992))
    assert problem is not None and '\n' not in problem
    assert 'net.core.wmem_max is 212992 bytes' in problem
    assert 'sysctl -w net.core.wmem_max=1048576' in problem


def test_a_cap_at_or_above_the_buffer_or_no_profile_says_nothing(tmp_path: Path) -> None:
    profile = str(ROOT / 'config' / 'fastdds_large_data.xml')
    assert send_buffer_problem(profile, _wmem(tmp_path, 1048576)) is None
    assert send_buffer_problem('', _wmem(tmp_path, 1)) is None
    no_buffer = tmp_path / 'profile.xml'
    no_buffer.write_text('<profiles/>')
    assert send_buffer_problem(str(no_buffer), _wmem(tmp_path, 1)) is None
    assert send_buffer_problem(profile, tmp_path / 'missing') is None
