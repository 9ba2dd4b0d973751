#!/usr/bin/env bash
# The demo behind `make run`, a closed loop: start the IK node with the default robot and
# the mock joint_trajectory_controller (Jazzy's rules, joint_states at 100 Hz from its
# command), send the paper's example target through the solve_ik service and print the
# answer, then stream a 5 cm teleop circle for 5 s and print the tracking and the mock
# controller's figures (trajectories rejected, largest commanded |v|, |a|, |jerk| against
# the limits); the node and the controller keep running until Ctrl-C.
#
#   scripts/run_demo.sh [--once] [--params-file YAML]
#     --once         stop the node after the call (non-interactive check)
#
# Environment: VENV (default <repo>/.venv), DEMO_WAIT (seconds to wait for the service,
# default 600: on a machine's first run the node compiles its kernels, about a minute,
# before it serves), DEMO_RESPONSE_TIMEOUT (seconds to wait for the answer, default 600: the
# first solve compiles numba kernels), SKIP_SETUP=1 to skip scripts/setup_env.sh,
# DEMO_DELAY (a slow link to the controller, in seconds: 0.05 delivers every trajectory
# 50 ms after it was sent, 0:0.1 uniform in [0, 100 ms], order kept; default 0), e.g.
#   DEMO_DELAY=0.05 make run
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${VENV:-$ROOT/.venv}"
[[ "$VENV" = /* ]] || VENV="$PWD/$VENV"
PY="$VENV/bin/python"
PARAMS="config/seed_7dof.yaml"
ONCE=0
WAIT="${DEMO_WAIT:-600}"
RESPONSE_TIMEOUT="${DEMO_RESPONSE_TIMEOUT:-600}"
DELAY="${DEMO_DELAY:-0}"
DELAY_MIN="${DELAY%%:*}"
DELAY_MAX="${DELAY#*:}"
number='^[0-9]*\.?[0-9]+$'
if [[ ! "$DELAY_MIN" =~ $number || ! "$DELAY_MAX" =~ $number ]]; then
  echo "run_demo.sh: DEMO_DELAY must be SECONDS or MIN:MAX seconds, got '$DELAY'" >&2
  exit 2
fi

while [[ $# -gt 0 ]]; do
  case "$1" in
    --once) ONCE=1 ;;
    --params-file) PARAMS="$2"; shift ;;
    -h|--help) sed -n '2,18p' "${BASH_SOURCE[0]}"; exit 0 ;;
    *) echo "run_demo.sh: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done

cd "$ROOT"
say() { printf '[demo] %s\n' "$*"; }

if [[ "${SKIP_SETUP:-0}" != 1 ]]; then
  bash "$ROOT/scripts/setup_env.sh" || exit 1
fi
if [[ ! -f "$ROOT/ros2_residual_ik/ros/node.py" ]]; then
  say "ros2_residual_ik/ros/node.py does not exist yet: the node has not been written" >&2
  exit 1
fi

NODE_PID=""
CTRL_PID=""
stop_pid() {
  local pid=$1 what=$2
  [[ -n "$pid" ]] || return 0
  if kill -0 "$pid" 2>/dev/null; then
    say "stopping the $what (pid $pid)…"
    # A background job of a non-interactive shell ignores SIGINT, so send SIGTERM
    # (rclpy shuts down cleanly on it), and SIGKILL if it does not stop in 5 s.
    kill -TERM "$pid" 2>/dev/null
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -0 "$pid" 2>/dev/null && kill -KILL "$pid" 2>/dev/null
  fi
  wait "$pid" 2>/dev/null
}
stop_node() {
  stop_pid "$CTRL_PID" "mock controller"; CTRL_PID=""
  stop_pid "$NODE_PID" "node"; NODE_PID=""
}
trap 'stop_node; exit 130' INT TERM
trap 'stop_node' EXIT

say "starting the node: residual_ik_node --ros-args --params-file $PARAMS"
"$PY" -m ros2_residual_ik.ros.node --ros-args --params-file "$PARAMS" &
NODE_PID=$!
say "starting the mock controller: residual_ik_mock_controller --ros-args -p robot_file:=$PARAMS" \
  "-p delivery_delay:=$DELAY_MIN -p delivery_delay_max:=$DELAY_MAX"
"$PY" -m ros2_residual_ik.ros.mock_controller --ros-args -p robot_file:="$PARAMS" \
  -p report_period:=5.0 -p delivery_delay:="$DELAY_MIN" -p delivery_delay_max:="$DELAY_MAX" &
CTRL_PID=$!

say "sending the paper's example target (same as: residual-ik call --paper-example)…"
say "(the first solve after a fresh install compiles numba kernels and can take minutes)"
# the program of this tree (as the node above), not whichever residual-ik is installed
"$PY" -m ros2_residual_ik.cli call --paper-example --wait "$WAIT" \
  --response-timeout "$RESPONSE_TIMEOUT" --echo-trajectory /joint_trajectory &
CALL_PID=$!
while kill -0 "$CALL_PID" 2>/dev/null; do
  if ! kill -0 "$NODE_PID" 2>/dev/null; then
    kill "$CALL_PID" 2>/dev/null
    wait "$NODE_PID"; rc=$?
    NODE_PID=""
    say "the node exited (code $rc) before answering" >&2
    exit 1
  fi
  sleep 0.2
done
wait "$CALL_PID"; CALL_RC=$?
if [[ $CALL_RC -ne 0 && $CALL_RC -ne 1 ]]; then
  say "the call failed (exit code $CALL_RC)" >&2
  exit "$CALL_RC"
fi

sleep 1   # the paper's motion ends; the circle starts where it left the arm
say "streaming a teleop circle (same as: residual-ik teleop-circle --config $PARAMS)…"
"$PY" -m ros2_residual_ik.cli teleop-circle --config "$PARAMS" --duration 5
CIRCLE_RC=$?
sleep 2   # the arm comes to rest: the mock controller logs its last motion's largest
          # commanded |v|, |a|, |jerk| against the limits (teleop-circle printed them over
          # the whole run, with the trajectories rejected)
if [[ $ONCE == 1 ]]; then
  stop_node
  [[ $CALL_RC -ne 0 ]] && exit "$CALL_RC"
  exit "$CIRCLE_RC"
fi
say "the node and the mock controller keep running (pids $NODE_PID, $CTRL_PID); try in"
say "another shell:"
say "  $VENV/bin/residual-ik call --target \"2.0 0.5 1.5 0 0 0 1\" --position-only"
say "  $VENV/bin/residual-ik teleop-circle --rate 100"
say "Ctrl-C stops them."
wait "$NODE_PID"
