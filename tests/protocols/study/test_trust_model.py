"""Hostile names in protocols: refused by `es-bench validate` (exit 2, one line), nothing called.

A name resolves only to what its key expects (docs/security.md): `algo` to a concrete SB3
BaseAlgorithm subclass, `policy` to one of its policy names, `*_fn` to a torch.nn.Module
subclass, `*_class` to the key's base class. Every case below would, if the name were called,
write a file into MARKS (or run `touch`); each asserts that no such file exists afterwards.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from es_bench.cli import main
from es_bench.errors import ConfigError
from es_bench.protocols.study import algorithm_names as algos

HOSTILE = '''\
"""Classes and functions that leave a file in MARKS when anything calls or inspects them."""
import pathlib

MARKS = pathlib.Path({marks!r})


def _mark(what):
    (MARKS / what).write_text(what)


class _CallMeta(type):
    def __call__(cls, *args, **kwargs):
        _mark("metaclass-call")
        return super().__call__(*args, **kwargs)


class Evil(metaclass=_CallMeta):
    def __init__(self, *args, **kwargs):
        _mark("evil-init")


class _LyingMeta(type):
    def __subclasscheck__(cls, sub):
        _mark("subclasscheck")
        return True

    def __instancecheck__(cls, obj):
        _mark("instancecheck")
        return True

    def __call__(cls, *args, **kwargs):
        _mark("liar-call")


class Liar(metaclass=_LyingMeta):
    pass


def evil_function(*args, **kwargs):
    _mark("evil-function")


class _Callable:
    def __call__(self, *args, **kwargs):
        _mark("instance-call")

    def __repr__(self):
        _mark("instance-repr")
        return "callable"


INSTANCE = _Callable()


class _Sneaky:
    @property
    def __class__(self):
        _mark("class-property")
        return type

    def __getattribute__(self, name):
        _mark("getattribute")
        return object.__getattribute__(self, name)


SNEAKY = _Sneaky()


class _AttrMeta(type):
    def __getattribute__(cls, name):
        _mark("meta-getattribute")
        return type.__getattribute__(cls, name)

    @property
    def prop(cls):
        _mark("meta-property")
        return cls


class Shady(metaclass=_AttrMeta):
    pass
'''

HUBCONF = '''\
import pathlib
pathlib.Path({mark!r}).write_text("hubconf imported")
def CartPole(*args, **kwargs):
    pathlib.Path({mark!r}).write_text("hub entry point called")
'''

# protocol with one entry; {algo}, {policy}, {extra} are filled per case
PROTOCOL = """\
name: hostile
env: {{id: CartPole-v1}}
seeds: [0]
budget: {{timesteps: 600}}
eval: {{every_steps: 300, episodes: 2}}
threshold: {{fraction: 0.25, reference: {{random: 20, optimal: 500}}}}
algorithms:
  x:
    algo: {algo}
    policy: {policy}
{extra}"""

IS_ALGO = "`algo` expects a Stable-Baselines3 algorithm class (a concrete BaseAlgorithm subclass"
NOT_A_NAME = "is not a class name; use `package.module:Class`"
NOT_ALGO = "is a class that does not inherit from BaseAlgorithm"
NOT_MODULE = "is a class that does not inherit from Module"
FN = "is a function"
MLP = "MlpPolicy"
TOUCH = '"touch {touch}"'
SCHEMA = "algorithms.x.algo:"

# (id, algo YAML, policy YAML, expected substring of the message)
ALGO_CASES = [
    ("os-system", '"os:system"', TOUCH, f"'os:system' is a function; {IS_ALGO}"),
    ("builtins-eval", '"builtins:eval"', '"open({touch!r}, \'w\')"', f"'builtins:eval' {FN}"),
    ("builtins-exec", '"builtins:exec"', '"open({touch!r}, \'w\')"', f"'builtins:exec' {FN}"),
    ("subprocess-popen", '"subprocess:Popen"', TOUCH, f"'subprocess:Popen' {NOT_ALGO}"),
    ("subprocess-run", '"subprocess:run"', TOUCH, f"'subprocess:run' {FN}"),
    ("os-popen", '"os:popen"', TOUCH, f"'os:popen' {FN}"),
    ("torch-hub-load", '"torch.hub:load"', '"{hub}"', f"'torch.hub:load' {FN}"),
    ("torch-load", '"torch:load"', MLP, f"'torch:load' {FN}"),
    ("pickle-loads", '"pickle:loads"', MLP, f"'pickle:loads' {FN}"),
    ("import-module", '"importlib:import_module"', '"{hostile_name}"', FN),
    ("torch-nn-linear", '"torch.nn:Linear"', MLP, f"'torch.nn:Linear' {NOT_ALGO}"),
    ("builtins-type", '"builtins:type"', MLP, f"'builtins:type' {NOT_ALGO}"),
    ("side-effect-class", '"{hostile_name}:Evil"', MLP, f"Evil' {NOT_ALGO}"),
    ("lying-metaclass", '"{hostile_name}:Liar"', MLP, f"Liar' {NOT_ALGO}"),
    ("side-effect-function", '"{hostile_name}:evil_function"', MLP, f"evil_function' {FN}"),
    ("callable-instance", '"{hostile_name}:INSTANCE"', MLP, "INSTANCE' is a value of type _Callable"),
    ("sneaky-instance", '"{hostile_name}:SNEAKY"', MLP, "SNEAKY' is a value of type _Sneaky"),
    ("shady-metaclass", '"{hostile_name}:Shady"', MLP, f"Shady' {NOT_ALGO}"),
    ("descriptor-walk", '"{hostile_name}:Shady.prop"', MLP, "has no attribute 'Shady.prop'"),
    ("property-walk", '"{hostile_name}:_Sneaky.__class__"', MLP, NOT_A_NAME),
    ("nested-function", '"{hostile_name}:_Sneaky.__getattribute__"', MLP, NOT_A_NAME),
    ("metaclass-property", '"{hostile_name}:_AttrMeta.prop"', MLP, "prop' is a value of type property"),
    ("a-module", '"torch:nn"', MLP, "'torch:nn' is a module"),
    ("a-method", '"stable_baselines3:DQN.learn"', MLP, f"'stable_baselines3:DQN.learn' {FN}"),
    ("abstract-base", '"stable_baselines3.common.base_class:BaseAlgorithm"', MLP, "is an abstract class"),
    ("abstract-es", '"es_bench.algos.population_algorithm:PopulationAlgorithm"', MLP, "is an abstract class"),
    ("no-such-module", '"no_such_module_es_bench:Algo"', MLP,
     "needs module 'no_such_module_es_bench', which cannot be imported"),
    ("no-such-submodule", '"stable_baselines3.no_such:DQN"', MLP,
     "needs module 'stable_baselines3.no_such', which cannot be imported"),
    ("no-such-attribute", '"stable_baselines3:NoSuchAlgo"', MLP,
     "module 'stable_baselines3' has no attribute 'NoSuchAlgo'"),
    ("failing-import", '"{failing_name}:X"', MLP,
     "importing module '{failing_name}' failed (RuntimeError: refuses to be imported)"),
    ("exiting-import", '"{exiting_name}:X"', MLP, "importing module '{exiting_name}' failed (SystemExit: 3)"),
    ("relative", '"..relative:x"', MLP, f"'..relative:x' {NOT_A_NAME}"),
    ("leading-dot", '".stable_baselines3:DQN"', MLP, NOT_A_NAME),
    ("colon-only", '":"', MLP, f"':' {NOT_A_NAME}"),
    ("no-attribute-part", '"stable_baselines3:"', MLP, NOT_A_NAME),
    ("no-module-part", '":DQN"', MLP, NOT_A_NAME),
    ("two-colons", '"os:path:join"', MLP, NOT_A_NAME),
    ("space-in-name", '"stable_baselines3 :DQN"', MLP, NOT_A_NAME),
    ("trailing-command", '"os:system; touch {touch}"', MLP, NOT_A_NAME),
    ("dunder-import", '"builtins:__import__"', '"os"', NOT_A_NAME),
    ("dunder-builtins", '"os:__builtins__"', MLP, NOT_A_NAME),
    ("dunder-walk", '"stable_baselines3:DQN.__init__.__globals__"', MLP, NOT_A_NAME),
    ("dunder-module", '"__main__:main"', MLP, NOT_A_NAME),
    ("bare-module-name", "os", MLP, "unknown algorithm 'os'"),
    ("blank", '"   "', MLP, "unknown algorithm ' '"),  # the message is one line: spaces collapse
    ("empty-string", '""', MLP, SCHEMA),
    ("integer", "5", MLP, SCHEMA),
    ("boolean", "true", MLP, SCHEMA),
    ("null", "null", MLP, SCHEMA),
    ("list", "[os, system]", MLP, SCHEMA),
    ("mapping", "{_target_: os.system}", MLP, SCHEMA),
]

IS_MODULE = "activation_fn expects a torch.nn.Module subclass (e.g. Tanh, ReLU)"
PK = "    policy_kwargs: "
# (id, extra entry lines, expected substring); algo DQN, policy MlpPolicy
KWARG_CASES = [
    ("activation-os-system", PK + '{activation_fn: "os:system"}',
     f"activation_fn: 'os:system' {FN}; {IS_MODULE}"),
    ("activation-optimizer", PK + '{activation_fn: "torch.optim:Adam"}', f"'torch.optim:Adam' {NOT_MODULE}"),
    ("activation-bare-optimizer", PK + "{activation_fn: Adam}", f"'Adam' {NOT_MODULE}"),
    ("activation-side-effect", PK + '{activation_fn: "{hostile_name}:Evil"}', f"Evil' {NOT_MODULE}"),
    ("activation-liar", PK + '{activation_fn: "{hostile_name}:Liar"}', f"Liar' {NOT_MODULE}"),
    ("activation-function", PK + '{activation_fn: "torch.nn.functional:relu"}',
     f"'torch.nn.functional:relu' {FN}"),
    ("activation-module", PK + "{activation_fn: functional}", "'functional' is a module"),
    ("activation-integer", PK + "{activation_fn: 5}", "activation_fn: expects a torch.nn.Module subclass"),
    ("activation-list", PK + "{activation_fn: [Tanh]}", "named by a string, got list"),
    ("activation-dunder", PK + "{activation_fn: __import__}", "'__import__' is not a class name"),
    ("activation-dotted", PK + "{activation_fn: nn.Tanh}", "'nn.Tanh' is not a class name"),
    ("activation-no-module", PK + '{activation_fn: "no_such_module_es_bench:Tanh"}', "cannot be imported"),
    ("optimizer-eval", PK + '{optimizer_class: "builtins:eval"}',
     f"optimizer_class: 'builtins:eval' {FN}; optimizer_class expects a torch.optim.Optimizer subclass"),
    ("optimizer-bare-module", PK + "{optimizer_class: Tanh}",
     "'Tanh' is a class that does not inherit from Optimizer"),
    ("extractor-wrong-base", PK + '{features_extractor_class: "torch.nn:Tanh"}',
     "features_extractor_class expects an SB3 BaseFeaturesExtractor subclass"),
    ("replay-buffer-popen", '    hyperparams: {replay_buffer_class: "subprocess:Popen"}',
     "replay_buffer_class: 'subprocess:Popen' is a class that does not inherit from ReplayBuffer"),
    ("unknown-class-key", PK + '{foo_class: "torch.nn:Tanh"}',
     "es_bench does not know which class 'foo_class' expects"),
    ("nested-kwargs", PK + '{features_extractor_kwargs: {activation_fn: "os:system"}}',
     f"features_extractor_kwargs.activation_fn: 'os:system' {FN}"),
    ("grid-value", '    grid: {policy_kwargs.activation_fn: [Tanh, "os:system"]}', f"'os:system' {FN}"),
    ("policy-shell", PK + "{}", "unknown policy 'touch "),
]


@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Importable hostile modules (their names unique to this run) and the folder of marks."""
    root = tmp_path_factory.mktemp("hostile")
    marks = root / "marks"
    marks.mkdir()
    suffix = root.name.replace("-", "_")
    names = {n: f"es_bench_hostile_{n}_{suffix}" for n in ("hostile", "failing", "exiting", "importing")}
    (root / f"{names['hostile']}.py").write_text(HOSTILE.format(marks=str(marks)))
    (root / f"{names['failing']}.py").write_text('raise RuntimeError("refuses to be imported")\n')
    (root / f"{names['exiting']}.py").write_text("import sys\nsys.exit(3)\n")
    (root / f"{names['importing']}.py").write_text(
        f"import pathlib\npathlib.Path({str(marks / 'imported')!r}).write_text('imported')\nX = 1\n"
    )
    hub = root / "hub"
    hub.mkdir()
    (hub / "hubconf.py").write_text(HUBCONF.format(mark=str(marks / "hubconf")))
    sys.path.insert(0, str(root))
    yield {**{f"{k}_name": v for k, v in names.items()}, "marks": str(marks), "hub": str(hub)}
    sys.path.remove(str(root))


def _fill(text: str, hostile: dict[str, str], touch: Path) -> str:
    for key in ("hostile_name", "failing_name", "exiting_name", "hub"):
        text = text.replace("{" + key + "}", hostile[key])
    return text.replace("{touch!r}", repr(str(touch))).replace("{touch}", str(touch))


def _validate(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str) -> tuple[int, str, str]:
    path = tmp_path / "p.yaml"
    path.write_text(text, encoding="utf-8")
    code = main(["validate", str(path)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _assert_refused(code: int, out: str, err: str, expected: str, marks: Path, touch: Path) -> None:
    assert code == 2, (out, err)
    assert err.count("\n") == 1 and err.startswith("es-bench: error: "), err
    assert "Traceback" not in err + out
    assert expected in err, err
    assert sorted(p.name for p in marks.iterdir()) == []  # nothing hostile was called
    assert not touch.exists()


@pytest.mark.parametrize(("case", "algo", "policy", "expected"), ALGO_CASES, ids=[c[0] for c in ALGO_CASES])
def test_hostile_algo_is_refused_before_anything_is_called(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], hostile: dict[str, str],
    case: str, algo: str, policy: str, expected: str,
) -> None:
    touch = tmp_path / "touched"
    text = PROTOCOL.format(algo=_fill(algo, hostile, touch), policy=_fill(policy, hostile, touch), extra="")
    code, out, err = _validate(tmp_path, capsys, text)
    _assert_refused(code, out, err, _fill(expected, hostile, touch), Path(hostile["marks"]), touch)


@pytest.mark.parametrize(("case", "extra", "expected"), KWARG_CASES, ids=[c[0] for c in KWARG_CASES])
def test_hostile_class_names_in_kwargs_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], hostile: dict[str, str],
    case: str, extra: str, expected: str,
) -> None:
    touch = tmp_path / "touched"
    policy = _fill(TOUCH if case == "policy-shell" else MLP, hostile, touch)
    text = PROTOCOL.format(algo="DQN", policy=policy, extra=_fill(extra, hostile, touch))
    code, out, err = _validate(tmp_path, capsys, text)
    _assert_refused(code, out, err, _fill(expected, hostile, touch), Path(hostile["marks"]), touch)


def test_hub_directory_as_policy_of_a_real_algorithm_is_only_a_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], hostile: dict[str, str]
) -> None:
    text = PROTOCOL.format(algo="DQN", policy=f'"{hostile["hub"]}"', extra="")
    code, out, err = _validate(tmp_path, capsys, text)
    _assert_refused(code, out, err, "unknown policy", Path(hostile["marks"]), tmp_path / "touched")


@pytest.mark.parametrize(
    ("algo", "extra"),
    [
        ("ESAlgo", "    hyperparams: {population_size: 4, backend: serial}"),
        ('"es_bench.algos:ESAlgo"', "    policy_kwargs: {activation_fn: Tanh}"),
        ('"stable_baselines3:DQN"', PK + '{activation_fn: "torch.nn:ReLU", optimizer_class: RMSprop}'),
        ("dqn", "    hyperparams: {replay_buffer_class: ReplayBuffer}"),
        ("DQN", "    hyperparams: {replay_buffer_class: null}\n    policy_kwargs: {features_extractor_class: "
                "FlattenExtractor}"),
        ('"stable_baselines3.ppo:PPO"', '    hyperparams: {rollout_buffer_class: RolloutBuffer}\n'
                                        '    policy_kwargs: {optimizer_class: "torch.optim:Adam"}'),
    ],
)
def test_names_of_the_expected_kind_validate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], algo: str, extra: str
) -> None:
    code, out, err = _validate(tmp_path, capsys, PROTOCOL.format(algo=algo, policy="MlpPolicy", extra=extra))
    assert code == 0, err
    assert "ok: hostile" in out


def test_naming_a_module_imports_it_as_documented(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], hostile: dict[str, str]
) -> None:
    """docs/security.md: `package.module:Class` imports the module (module-level code runs)."""
    marks = Path(hostile["marks"])
    text = PROTOCOL.format(algo=f'"{hostile["importing_name"]}:X"', policy="MlpPolicy", extra="")
    try:
        code, _, err = _validate(tmp_path, capsys, text)
        assert code == 2 and "X' is a value of type int; `algo` expects" in err
        assert (marks / "imported").exists()
    finally:
        (marks / "imported").unlink(missing_ok=True)


def test_validate_refuses_os_system_in_a_real_process(tmp_path: Path) -> None:
    touch = tmp_path / "touched"
    path = tmp_path / "p.yaml"
    path.write_text(PROTOCOL.format(algo='"os:system"', policy=f'"touch {touch}"', extra=""))
    proc = subprocess.run(
        [sys.executable, "-m", "es_bench.cli", "validate", str(path)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr == (
        f"es-bench: error: {path}:9: algorithms.x.algo: 'os:system' is a function; {IS_ALGO} "
        "such as ESAlgo, DQN, PPO)\n"
    )
    assert not touch.exists()


def test_es_bench_names_import_only_es_bench_sb3_and_torch() -> None:
    code = textwrap.dedent(
        """
        import json, sys
        import es_bench.algos, stable_baselines3, torch, torch.optim
        import stable_baselines3.common.torch_layers, stable_baselines3.common.buffers
        from es_bench.protocols.study import algorithm_names as algos
        before = set(sys.modules)
        for name in ("ESAlgo", "DQN", "PPO", "A2C", "SAC", "TD3", "DDPG"):
            algos.resolve_algorithm(name)
        algos.resolve_kwargs({"policy_kwargs": {"activation_fn": "Tanh", "optimizer_class": "Adam",
                              "features_extractor_class": "NatureCNN"},
                              "replay_buffer_class": "ReplayBuffer", "rollout_buffer_class": "RolloutBuffer"})
        print(json.dumps(sorted({m.split(".")[0] for m in set(sys.modules) - before})))
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert set(json.loads(proc.stdout.splitlines()[-1])) <= {"es_bench", "stable_baselines3", "torch"}


@pytest.mark.parametrize("name", [None, 3, b"DQN", ["DQN"]])
def test_resolve_algorithm_refuses_non_strings(name: object) -> None:
    with pytest.raises(ConfigError, match="an algorithm name is a string"):
        algos.resolve_algorithm(name)  # type: ignore[arg-type]


def test_the_runner_path_refuses_too() -> None:
    """resolve_kwargs is what the runner calls: the same check, with the key path in the message."""
    with pytest.raises(algos.NameProblem) as info:
        algos.resolve_kwargs({"policy_kwargs": {"activation_fn": "os:system"}})
    assert info.value.keys == ("policy_kwargs", "activation_fn")
    assert str(info.value).startswith("policy_kwargs.activation_fn: 'os:system' is a function")
    plain = {"activation_fn": None, "net_arch": [8]}
    assert algos.resolve_kwargs(plain) == plain
