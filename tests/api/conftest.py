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
