"""Every test's kind, so that a run can pick one (`pytest -m unit`): a pytest plugin of the suite
(conftest.py loads it) holding the one table of kinds (docs/testing.md).

- unit: ROS-free code in this process (MuJoCo, torch, numpy, MCAP files): no ROS context, no
  DDS, no subprocess. Guarded: a unit test whose setup, call or teardown starts a process or
  initialises rclpy fails, naming this table.
- graph: real nodes over DDS (the `ros` fixture, NodeHarness), node processes, the `mo2mo`
  command line and other subprocesses.
- repo: the repository itself: lint, colcon, rosdep keys, the installed executables, setup.sh,
  the suite's own plugins (test_kinds.py).

A test's kind is, first to last: TESTS (by 'module::function', every parameter of it); graph
where it uses a fixture of GRAPH_FIXTURES (which it may get through other fixtures); its
module's in MODULES. A module in neither table fails the collection, so that no test goes
unclassified; so does a key of a table that names no module or function there is.
"""
from __future__ import annotations

import ast
from pathlib import Path
import sys

import pytest

UNIT, GRAPH, REPO = 'unit', 'graph', 'repo'
KINDS = (UNIT, GRAPH, REPO)

#: the suite's folder: the tables' paths are relative to it
HERE = Path(__file__).resolve().parent

#: fixtures that start a graph: a test using one (directly or through its fixtures) is graph
GRAPH_FIXTURES = frozenset({'ros'})

#: a test module's kind: what its tests are unless TESTS or GRAPH_FIXTURES say otherwise
MODULES = {
    'test_bag_io.py': UNIT,
    'test_bag_kinds.py': GRAPH,
    'test_calligraphy.py': UNIT,
    'test_characters.py': UNIT,
    'test_check_driver.py': GRAPH,
    'test_cli.py': GRAPH,
    'test_cli_daemon.py': GRAPH,
    'test_cli_habits.py': GRAPH,
    'test_cli_verbs.py': GRAPH,
    'test_colcon.py': REPO,
    'test_compiled_loop.py': UNIT,
    'test_control.py': UNIT,
    'test_control_loop.py': UNIT,
    'test_demo.py': GRAPH,
    'test_dtw.py': UNIT,
    'test_expert_hand.py': UNIT,
    'test_executables.py': REPO,
    'test_gan.py': UNIT,
    'test_gan_stroke_features.py': UNIT,
    'test_goal_resend.py': GRAPH,
    'test_headless.py': UNIT,
    'test_graph_processes.py': GRAPH,
    'test_harness.py': GRAPH,
    'test_import_rooms.py': REPO,
    'test_kinds.py': REPO,
    'test_lint.py': REPO,
    'test_live_view.py': UNIT,
    'test_lockstep_faults.py': GRAPH,
    'test_motion_copy_graph.py': GRAPH,
    'test_operator_model.py': UNIT,
    'test_parameters.py': GRAPH,
    'test_recorder.py': GRAPH,
    'test_recorder_diagnostics.py': GRAPH,
    'test_red_team.py': GRAPH,
    'test_robot_loop.py': GRAPH,
    'test_robot_registry.py': UNIT,
    'test_rosdep_keys.py': REPO,
    'test_safety.py': UNIT,
    'test_scoring.py': UNIT,
    'test_sensor_model.py': UNIT,
    'test_sim_robot.py': GRAPH,
    'test_skill_card.py': UNIT,
    'test_standard_interfaces.py': UNIT,
    'test_tf.py': GRAPH,
    'test_transfer.py': UNIT,
    'test_translator.py': GRAPH,
    'test_translators.py': UNIT,
    'test_two_pairs.py': GRAPH,
    'test_windowing.py': UNIT,
    'red_team/test_bag_recover.py': UNIT,
    'red_team/test_cli_input.py': UNIT,
    'red_team/test_estop.py': GRAPH,
    'red_team/test_graph_lifecycle.py': GRAPH,
    'red_team/test_interrupted.py': GRAPH,
    'red_team/test_lockstep_reannouncement.py': UNIT,
    'red_team/test_lying_drivers.py': GRAPH,
    'red_team/test_read_memory.py': UNIT,
    'red_team/test_refusals.py': GRAPH,
    'red_team/test_suite_guards.py': GRAPH,
}

#: tests of another kind than their module's (and than GRAPH_FIXTURES would make them)
TESTS = {
    # a subprocess in a ROS-free module: a writer under a file-size limit, the CLI, training
    'test_bag_io.py::test_a_write_that_fails_part_way_leaves_nothing_it_made': GRAPH,
    'test_gan.py::test_train_into_a_log_writes_a_line_per_epoch_and_no_bar': GRAPH,
    'test_translators.py::test_train_fits_an_expert_hand_from_bags_without_torch': GRAPH,
    'test_headless.py::test_a_batch_on_two_processes_stops_on_ctrl_c_and_resumes': GRAPH,
    'test_headless.py::test_a_failing_trial_or_a_dead_worker_stops_the_batch_saying_why': GRAPH,
    'test_headless.py::test_a_trial_headless_matches_the_graph_on_the_written_span': GRAPH,
    'test_headless.py::test_a_trial_headless_equals_the_graph_message_by_message_without_sensor_noise':
        GRAPH,
    'test_transfer.py::test_transfer_command_reduced_end_to_end': GRAPH,
    'test_transfer.py::test_transfer_interrupted_stops_its_graph_and_resumes_without_one': GRAPH,
    'test_live_view.py::test_the_executable_serves_a_client_stops_on_sigint_and_refuses_bad_parameters':
        GRAPH,
    'red_team/test_bag_recover.py::test_precious_mcap_that_is_not_mcap_is_refused_and_left_byte_for_byte':
        GRAPH,
    'red_team/test_cli_input.py::test_a_timeout_that_is_not_a_wait_is_refused_at_once': GRAPH,
    'red_team/test_cli_input.py::test_a_finite_timeout_with_no_graph_ends_in_its_time': GRAPH,
    # ROS-free tests in graph modules
    'test_cli.py::test_ros_args_are_split_off_as_a_node_splits_them': UNIT,
    'test_cli_habits.py::test_hidden_names_are_ros2clis': UNIT,
    'test_cli_habits.py::test_a_field_path_selects_and_refuses_naming_what_is_there': UNIT,
    'test_cli_habits.py::test_a_stamp_is_read_from_the_cdr_bytes_and_the_rate_is_on_that_clock':
        UNIT,
    'test_cli_verbs.py::test_play_publishes_each_message_when_due_at_the_rate_and_the_clock_never_goes_back':
        UNIT,
    'test_harness.py::test_private_localhost_domain': UNIT,
    'test_robot_loop.py::test_raw_messages_deserialize_to_the_values_packed': UNIT,
    'test_robot_loop.py::test_robot_loop_yaml_equals_the_code_defaults': UNIT,
    'red_team/test_estop.py::test_the_loop_latches_an_estop_until_resume_then_zero_force_until_a_mode':
        UNIT,
    'red_team/test_interrupted.py::test_a_bag_cut_short_is_no_trial_and_a_resumed_run_records_it_again':
        UNIT,
    'red_team/test_refusals.py::test_a_skill_is_taken_in_either_spelling_and_anything_else_names_the_allowed':
        UNIT,
    'red_team/test_refusals.py::test_the_servers_own_reason_is_found_in_its_log': UNIT,
    # the repository's own scripts (setup.sh, test.sh), run as a user runs them
    'test_cli_habits.py::test_sourced_setup_leaves_the_shell_options_as_they_were': REPO,
    'test_cli_habits.py::test_a_failed_setup_fails_fast_executed_and_leaves_a_sourcing_shell_unchanged':
        REPO,
    'test_cli_habits.py::test_the_test_command_takes_pytests_arguments_not_setups': REPO,
}

TABLE = 'test/kinds.py'
#: an item's kind as kind_of found it (what the guard reads; -m reads the marker added with it)
KIND = pytest.StashKey[str]()


def _module_key(path: Path) -> str | None:
    """The tables' name of a test module: its path under the suite's folder (None: outside)."""
    try:
        return path.resolve().relative_to(HERE).as_posix()
    except ValueError:
        return None


def _check_tables() -> list[str]:
    """What the tables name that is not there: a module, a function of a module, a kind."""
    wrong = [f'{key}: no such test module' for key in MODULES if not (HERE / key).is_file()]
    wrong += [f'{key}: kind {kind!r} is none of {", ".join(KINDS)}'
              for key, kind in {**MODULES, **TESTS}.items() if kind not in KINDS]
    functions: dict[str, set[str]] = {}
    for key in TESTS:
        module, _, function = key.partition('::')
        if module not in functions:
            file = HERE / module
            functions[module] = {node.name for node in ast.parse(file.read_text()).body
                                 if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                                 } if file.is_file() else set()
        if function not in functions[module]:
            wrong.append(f'{key}: no such test function')
    return wrong


def pytest_configure(config):
    wrong = _check_tables()
    if wrong:
        raise pytest.UsageError(f'{TABLE} names what is not there: {"; ".join(wrong)}')


def _kinds_asked(config) -> object | None:
    """The -m expression when it names kinds only (then a module can be judged unasked by the
    kinds it holds, before it is imported); None otherwise."""
    markexpr = config.option.markexpr
    if not markexpr:
        return None
    from _pytest.mark.expression import Expression
    try:
        expression = Expression.compile(markexpr)
    except SyntaxError:
        return None      # pytest says what is wrong with it
    return expression if expression.idents() <= set(KINDS) else None


def pytest_ignore_collect(collection_path, config):
    """Under `-m unit` (an expression of kinds only), a module none of whose tests can be of a
    kind asked for is not even imported: a unit run does not load rclpy for the graph tests."""
    if collection_path.suffix != '.py' or not collection_path.name.startswith('test_'):
        return None
    key = _module_key(collection_path)
    if key not in MODULES:
        return None          # not the suite's, or unclassified: collected, and refused there
    expression = _kinds_asked(config)
    if expression is None:
        return None
    # GRAPH_FIXTURES make any test graph: only collection knows which use them
    possible = {MODULES[key], GRAPH} | {kind for test, kind in TESTS.items()
                                        if test.partition('::')[0] == key}
    if not any(expression.evaluate(lambda name, kind=kind, **_: name == kind) for kind in possible):
        return True
    return None


def kind_of(item) -> str | None:
    """The item's kind by the tables (None: its module is in neither)."""
    # a suite outside this folder that loads the plugin marks its own: the closest mark wins (a
    # function's @pytest.mark.graph in a module whose pytestmark is unit)
    own = next((mark.name for mark in item.iter_markers() if mark.name in KINDS), None)
    if own is not None:
        return own
    module = _module_key(item.path)
    function = getattr(item, 'originalname', item.name)
    if f'{module}::{function}' in TESTS:
        return TESTS[f'{module}::{function}']
    if GRAPH_FIXTURES & set(getattr(item, 'fixturenames', ())):
        return GRAPH
    return MODULES.get(module)


@pytest.hookimpl(tryfirst=True)      # before -m deselects by the markers given here
def pytest_collection_modifyitems(session, config, items):
    unclassified = set()
    for item in items:
        kind = kind_of(item)
        if kind is None:
            unclassified.add(_module_key(item.path) or str(item.path))
        else:
            item.stash[KIND] = kind
            item.add_marker(getattr(pytest.mark, kind))
    if unclassified:
        raise pytest.UsageError(
            f'{", ".join(sorted(unclassified))}: no kind; add it to MODULES in {TABLE} '
            f'({" | ".join(KINDS)}; docs/testing.md)')


# --- the guard: a unit test starts no process and no ROS context ----------------------------
#: the audit events of starting a process (os.exec* replaces this one: a test's end, too)
PROCESS_EVENTS = frozenset({'subprocess.Popen', 'os.fork', 'os.forkpty', 'os.posix_spawn',
                            'os.spawn', 'os.system', 'os.exec', 'pty.spawn'})

_unit: str | None = None          # the node id of the unit test whose setup/call/teardown runs
_broken: list[str] = []           # what it did that a unit test must not


class NotAUnitTest(RuntimeError):
    pass


def _refuse(what: str) -> None:
    message = (f'{_unit} is a unit test and {what}: give it kind graph in {TABLE} '
               f'(TESTS), or keep it ROS-free and in this process')
    _broken.append(message)
    raise NotAUnitTest(message)


def _audit(event, args):
    if _unit is not None and event in PROCESS_EVENTS:
        _refuse(f'started a process ({event} {str(args[:2])[:120]})')


def _guard_contexts(context_module) -> None:
    init = context_module.Context.init

    def guarded_init(self, *args, **kwargs):
        if _unit is not None:
            _refuse('initialised a ROS context (rclpy.init: a DDS participant)')
        return init(self, *args, **kwargs)
    context_module.Context.init = guarded_init


_guarding = False


def pytest_collection_finish(session):
    """The guard, where unit tests are to run: an audit hook (it cannot be removed, and costs a
    test of one global per audited event) and rclpy's Context.init, wrapped once imported."""
    global _guarding
    if _guarding or not any(item.stash.get(KIND, None) == UNIT for item in session.items):
        return
    _guarding = True
    sys.addaudithook(_audit)
    from import_hooks import when_imported
    when_imported('rclpy.context', _guard_contexts)


def _guarded(item):
    global _unit
    if not _guarding or item.stash.get(KIND, None) != UNIT:
        return (yield)
    _unit, _broken[:] = item.nodeid, []
    try:
        result = yield
    finally:
        _unit = None
    if _broken:     # refused, and the test caught it: still a failure
        pytest.fail(_broken[0], pytrace=False)
    return result


pytest_runtest_setup = pytest.hookimpl(wrapper=True)(_guarded)
pytest_runtest_call = pytest.hookimpl(wrapper=True)(_guarded)
pytest_runtest_teardown = pytest.hookimpl(wrapper=True)(_guarded)
