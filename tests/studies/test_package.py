"""The study package sits on top of the plugin: it imports the plugin's
lower folders only, and nothing else in the plugin imports it."""
from tiny import PACKAGE, layer_violations, plugin_imports

#: What ``studies/`` may import of the plugin: its own modules and these.
BELOW = {'utils', 'visualization', 'evaluation'}


def test_the_pattern_reads_imports():
    """The test's own reading: relative imports of a sibling module and of
    a folder above, ``from . import x`` in the plugin's ``__init__``."""
    assert set(plugin_imports(PACKAGE / 'studies' / 'runner.py')) == {
        'utils', 'visualization', 'studies'
    }
    assert set(plugin_imports(PACKAGE / 'visualization' /
                              'curves.py')) == {'utils'}
    assert {'_quiet', 'datasets', 'models',
            'engine'} <= set(plugin_imports(PACKAGE / '__init__.py'))


def test_studies_import_downward_only():
    assert layer_violations('studies', BELOW) == []
