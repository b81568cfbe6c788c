"""How the render engine splits a render through the Python module into passes."""


def chunks(samples):
    """Sample counts of the passes: 1, 1, 2, 4, ... summing to ``samples``, so that
    the first image comes quickly and each pass doubles what was done."""
    out, done = [], 0
    while done < samples:
        k = min(max(done, 1), samples - done)
        out.append(k)
        done += k
    return out
