"""The benchmarks sit on top of the plugin: they import its lower folders
only, and nothing else in the plugin imports them."""
from tiny import PACKAGE, layer_violations, plugin_imports

#: What ``benchmarks/`` may import of the plugin: its own modules and these.
BELOW = {'utils', 'synthetic', 'ops', 'models', 'engine'}


def test_the_pattern_reads_the_benchmarks_imports():
    """A module importing sibling modules and two folders above."""
    assert set(plugin_imports(PACKAGE / 'benchmarks' / 'model_step.py')) == {
        'benchmarks', 'engine', 'utils'
    }


def test_benchmarks_import_downward_only():
    assert layer_violations('benchmarks', BELOW) == []
