from rlbam.cli import app

app()
