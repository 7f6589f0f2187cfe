from vsform.cli import app

app()
