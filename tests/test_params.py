"""Parameters: Table 2 defaults and refusal of non-physical values with the key named."""

import pytest

from catjump_opt.errors import ConfigError
from catjump_opt.params import (
    ChainParams,
    Environment,
    RobotParams,
    environment_from_table,
    robot_from_table,
)


def test_table2_defaults():
    p = RobotParams()
    assert p.fore.m == (0.15, 0.15, 0.195, 0.32)
    assert p.rear.l == (0.09, 0.12, 0.09, 0.15)
    assert p.fore.a == (0.045, 0.06, 0.045, 0.075)
    assert p.rear.V == (0.02, 0.34, 0.34, 0.34)
    assert p.fore.J[3] == pytest.approx(0.32 * 0.15**2 / 12)
    assert p.mass == pytest.approx(1.63)
    assert p.g == 9.81


@pytest.mark.parametrize("table,path", [
    ({"m": [0.1, 0.0, 0.1, 0.1]}, "robot.m[1]"),
    ({"l": [0.1, 0.1, -0.1, 0.1]}, "robot.l[2]"),
    ({"J": [0.0, 1e-4, 1e-4, 1e-4]}, "robot.J[0]"),
    ({"a": [0.045, 0.2, 0.045, 0.075]}, "robot.a[1]"),
    ({"a": [-0.01, 0.06, 0.045, 0.075]}, "robot.a[0]"),
    ({"rear": {"m": [0.1, 0.1, 0.1, -1]}}, "robot.rear.m[3]"),
    ({"m": [0.1, 0.1]}, "robot.m"),
    ({"m": [0.1, "x", 0.1, 0.1]}, "robot.m[1]"),
    ({"mass": 1.0}, "robot.mass"),
    ({"fore": {"colour": 1}}, "robot.fore.colour"),
    ({"g": "up"}, "robot.g"),
])
def test_bad_robot_values_name_the_key(table, path):
    with pytest.raises(ConfigError) as e:
        robot_from_table(table)
    assert e.value.path == path
    assert path in str(e.value)


def test_per_chain_override_and_scalar_broadcast():
    p = robot_from_table({"V": 0.0, "rear": {"m": [0.2, 0.2, 0.2, 0.3]}})
    assert p.fore.V == (0.0,) * 4 and p.rear.V == (0.0,) * 4
    assert p.rear.m == (0.2, 0.2, 0.2, 0.3) and p.fore.m == ChainParams().m


def test_environment_table():
    e = environment_from_table({"wall_x": -0.5, "mu": {"wall": 0.6}})
    assert e.wall_x == -0.5 and e.mu("wall") == 0.6 and e.mu("floor") == 1.0
    with pytest.raises(ConfigError, match="environment.ceiling"):
        environment_from_table({"ceiling": 1.0})
    with pytest.raises(ConfigError, match="environment.mu.wall"):
        environment_from_table({"mu": {"wall": -1}})
    with pytest.raises(ConfigError, match="environment.roof_y"):
        Environment(roof_y=-1.0)
