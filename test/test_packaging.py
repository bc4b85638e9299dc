"""The package builds with colcon as an ament_python package and installs its executables for ros2 run."""
from __future__ import annotations

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import REPO


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.find('name').text == 'imu_velocity'
    assert root.find('export/build_type').text == 'ament_python'
    deps = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'sensor_msgs', 'nav_msgs', 'geometry_msgs', 'std_srvs', 'diagnostic_msgs'} <= deps


def test_colcon_build(tmp_path):
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.exists():
        pytest.fail(f'colcon is not installed next to {sys.executable}; `make venv` installs it')
    src = tmp_path / 'src' / 'imu_velocity'
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns('.venv', '.git', 'out', 'build', 'install', 'log',
                                                             '*.egg-info', '__pycache__', 'bags'))
    proc = subprocess.run([str(colcon), 'build', '--packages-select', 'imu_velocity'], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lib = tmp_path / 'install' / 'imu_velocity' / 'lib' / 'imu_velocity'
    for exe in ('imu_driver', 'imu_driver_lifecycle', 'velocity_estimator', 'integration_comparison', 'imu-velocity'):
        assert (lib / exe).exists(), f'{exe} missing from {lib}'
    share = tmp_path / 'install' / 'imu_velocity' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'imu_velocity').exists()
    assert list((share / 'imu_velocity' / 'config').glob('*.yaml'))
