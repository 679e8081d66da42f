from __future__ import annotations

import pytest
from fastapi.testclient import TestClient


from service_helpers import ADMIN_KEY, auth


@pytest.fixture
def app_factory(make_settings):
    from sheetgauge.api.app import create_app

    clients = []

    def make(**overrides):
        client = TestClient(create_app(make_settings(**overrides)), raise_server_exceptions=False)
        client.__enter__()
        client.headers.update(auth(ADMIN_KEY))
        clients.append(client)
        return client

    yield make
    for c in clients:
        c.__exit__(None, None, None)


@pytest.fixture
def api(app_factory, db_url):
    """The app in-process on a fresh database (SQLite and PostgreSQL), admin key set."""
    return app_factory(database_url=db_url)


@pytest.fixture
def api_sqlite(app_factory):
    return app_factory()


@pytest.fixture(scope="module", params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def shared_api(request, tmp_path_factory):
    """One app per backend for a whole module (tests that must leave no trace share it)."""
    from sheetgauge.api.app import create_app
    from sheetgauge.settings import Settings

    root = tmp_path_factory.mktemp("shared-api")
    if request.param == "sqlite":
        url = f"sqlite:///{root / 'test.db'}"
    else:
        url = request.getfixturevalue("pg_server").create_database()
    settings = Settings(
        data_dir=root / "data", database_url=url, admin_key=ADMIN_KEY, workers=0,
        sync_wait_s=0.0, worker_poll_s=0.05, enable_test_jobs=True,
    )
    client = TestClient(create_app(settings), raise_server_exceptions=False)
    client.__enter__()
    client.headers.update(auth(ADMIN_KEY))
    yield client
    client.__exit__(None, None, None)
