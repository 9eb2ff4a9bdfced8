def test_import():
    import models  # noqa: F401
