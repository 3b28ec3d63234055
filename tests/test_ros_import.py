"""driftlab without ROS: ``import driftlab`` and every non-ROS module work, and ``driftlab.ros``
says in one line what to install.  Each check runs in a fresh interpreter in which ROS's
modules are blocked (``sys.modules[name] = None`` makes importing them fail, as if ROS were
not installed), so these tests need no ROS and run everywhere."""

from __future__ import annotations

import subprocess
import sys

ROS_MODULES = ("rospy", "rosgraph", "roslib", "rospkg", "genpy", "geometry_msgs", "std_msgs", "rosgraph_msgs")
BLOCK_ROS = f"import sys\nfor name in {ROS_MODULES!r}:\n    sys.modules[name] = None\n"


def run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCK_ROS + code], capture_output=True, text=True, timeout=120)


def test_every_non_ros_module_imports_without_ros():
    result = run(
        "import importlib, pathlib, driftlab\n"
        "root = pathlib.Path(driftlab.__file__).parent\n"
        "for path in sorted(root.rglob('*.py')):\n"
        "    parts = ('driftlab',) + path.relative_to(root).with_suffix('').parts\n"
        "    if parts[1] == 'ros' or parts[-1] == '__main__':\n"
        "        continue\n"
        "    name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except ModuleNotFoundError as error:\n"
        f"        if error.name.split('.')[0] in {ROS_MODULES!r}:\n"
        "            raise\n"
        "        print('skipped', name, 'without', error.name)  # another optional dependency\n"
        "assert '/usr/lib/python3/dist-packages' not in sys.path\n"
        "print('ok')\n"
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[-1] == "ok"


def test_importing_driftlab_ros_without_ros_names_the_install_command():
    result = run("from driftlab.errors import DriftlabError\n"
                 "try:\n"
                 "    import driftlab.ros\n"
                 "except DriftlabError as error:\n"
                 "    print(error)\n")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ROS 1 is not installed: run sudo bash tools/install-ros.sh"
