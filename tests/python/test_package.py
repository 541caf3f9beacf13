"""calib_client installed with pip from the build tree, offline, as a user would.

Run by ctest (python_package_test) with Debian's /usr/bin/python3, which sets
CALIBD, CALIBCTL, CALIB_MODELS_DIR and CALIB_PYTHON_STUBS (build/python, the
package's source tree). No PyPI: grpcio, protobuf, numpy, setuptools and wheel
come from Debian packages (scripts/install-deps.sh).

- A fresh `python3 -m venv --system-site-packages` gets the package with
  `pip install --no-index --no-build-isolation build/python` and runs the full
  flow in it (package_flow.py, isolated from this checkout with -I).
- Debian's python3 itself: `pip install --user --break-system-packages ...`
  into a temporary user base imports from there.
"""
import os
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(__file__))

from test_data_plane import Calibd  # noqa: E402

PACKAGE_DIR = os.environ.get("CALIB_PYTHON_STUBS", "build/python")
# Offline: --no-index (never reach for PyPI; the dependencies are Debian's),
# --no-build-isolation (an isolated build env would need setuptools and wheel
# from an index; this uses the installed ones).
PIP_FLAGS = ["--no-index", "--no-build-isolation", "--quiet"]


def run(args, **kwargs):
    process = subprocess.run(args, capture_output=True, text=True, **kwargs)
    if process.returncode != 0:
        raise AssertionError(f"{args} exited {process.returncode}:\n{process.stdout}\n"
                             f"{process.stderr}")
    return process


class PackageTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()

    def tearDown(self):
        self.tmp.cleanup()

    def test_venv_install_runs_the_full_flow(self):
        venv = os.path.join(self.tmp.name, "venv")
        started = time.monotonic()
        run([sys.executable, "-m", "venv", "--system-site-packages", venv])
        python = os.path.join(venv, "bin", "python")
        run([python, "-m", "pip", "install", *PIP_FLAGS, PACKAGE_DIR])
        print(f"venv + pip install: {time.monotonic() - started:.1f} s", file=sys.stderr)

        sim = os.path.join(self.tmp.name, "sim")
        run([os.environ["CALIBCTL"], "simulate", "--out", sim, "--seed", "5", "--duration-s", "30",
             "--loop-duration-s", "10", "--loops", "th-ff"])
        calibd = Calibd(self.tmp.name)
        self.addCleanup(calibd.stop)
        env = dict(os.environ, CALIB_SERVER="127.0.0.1:" + calibd.port,
                   CALIB_TOKEN_FILE=calibd.db + ".admin-token", CALIB_SIM=sim,
                   CALIB_VENV=os.path.realpath(venv))
        env.pop("CALIB_TOKEN", None)
        flow = os.path.join(os.path.dirname(os.path.abspath(__file__)), "package_flow.py")
        started = time.monotonic()
        process = subprocess.run([python, "-I", flow, "-v"], cwd=self.tmp.name, env=env,
                                 capture_output=True, text=True, timeout=900)
        print(process.stdout + process.stderr, file=sys.stderr)
        print(f"full flow: {time.monotonic() - started:.1f} s", file=sys.stderr)
        self.assertEqual(process.returncode, 0)

    def test_user_install_on_debian_python(self):
        user_base = os.path.join(self.tmp.name, "user")
        env = dict(os.environ, PYTHONUSERBASE=user_base)
        # Debian marks its python3 EXTERNALLY-MANAGED (PEP 668): pip refuses
        # even --user without --break-system-packages. With --user that
        # breaks nothing of Debian's: only the user base is written, and
        # --no-index keeps pip from replacing python3-grpcio/-protobuf.
        run([sys.executable, "-m", "pip", "install", "--user", "--break-system-packages",
             *PIP_FLAGS, PACKAGE_DIR], env=env)
        imported = run([sys.executable, "-c",
                        "import calib_client as cc; print(cc.__file__); "
                        "print(cc.CreateRobotRequest(robot_id='x').robot_id)"],
                       cwd=self.tmp.name, env=env)
        location, robot_id = imported.stdout.split()
        self.assertTrue(location.startswith(user_base), location)
        self.assertEqual(robot_id, "x")


if __name__ == "__main__":
    unittest.main()
