"""The study package sits on top of the plugin: it imports the plugin's
lower folders only, and nothing else in the plugin imports it."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / 'projects' / 'bevscope'
#: What ``studies/`` may import of the plugin: its own modules and these.
BELOW = {'utils', 'visualization', 'evaluation'}


def plugin_imports(path: Path):
    """The plugin folders (``utils``, ``studies``, ...) a module imports,
    from its relative and ``projects.bevscope`` imports."""
    own = path.relative_to(PACKAGE).parts[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = own[:len(own) - node.level + 1]
            parts = base + tuple((node.module or '').split('.'))
            names = [a.name for a in node.names] if not node.module else []
            for name in names or [None]:
                full = [p for p in parts + (name, ) if p]
                if full:
                    yield full[0]
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            modules = [a.name for a in node.names] if isinstance(
                node, ast.Import) else [node.module]
            for module in modules:
                parts = module.split('.')
                if parts[:2] == ['projects', 'bevscope'] and len(parts) > 2:
                    yield parts[2]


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
    for path in sorted((PACKAGE / 'studies').glob('*.py')):
        above = set(plugin_imports(path)) - BELOW - {'studies'}
        assert not above, f'{path.name} imports {sorted(above)}'
    for path in sorted(PACKAGE.rglob('*.py')):
        if path.relative_to(PACKAGE).parts[0] == 'studies':
            continue
        assert 'studies' not in set(plugin_imports(path)), path
