"""Storage: SQLAlchemy models, Alembic migrations, the image store and small repositories."""
