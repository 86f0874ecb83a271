"""A model file for the command line: a chain of three masses on springs,
a force on the first, the position of the last prescribed (index 7).

    servodae analyze examples/chain.py
    servodae solve examples/chain.py --method be-minimal --dt 0.01 --verify
"""

from servodae.models.chain import chain


def problem():
    return chain(3)
