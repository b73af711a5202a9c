# bidil-drive: the drive server, CPU only, as a non-root user.
#   docker build -f docker/Dockerfile -t bidil-drive .
#   docker run --rm -p 4567:4567 bidil-drive                      # the shipped cnn_dncp_v2
#   docker run --rm -p 4567:4567 -v $PWD/my.pt:/models/model.pt:ro bidil-drive /models/model.pt
ARG BASE=python:3.11-slim
FROM ${BASE}

# PIP_EXTRA: extra pip options (a local wheel folder, say). TORCH_INDEX: where the CPU build of
# torch comes from; an empty value takes torch from PyPI/PIP_EXTRA instead.
ARG PIP_EXTRA=""
ARG TORCH_INDEX="--extra-index-url https://download.pytorch.org/whl/cpu"
ARG TORCH="torch==2.13.0"
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/bidil PATH=/opt/bidil/bin:$PATH

RUN python3 -m venv /opt/bidil && /opt/bidil/bin/pip install ${PIP_EXTRA} ${TORCH_INDEX} "${TORCH}"

# dependencies first, from pyproject.toml alone, so a source change does not reinstall them
WORKDIR /src
COPY pyproject.toml README.md ./
RUN python3 -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" \
        > /tmp/requirements.txt \
    && /opt/bidil/bin/pip install ${PIP_EXTRA} -r /tmp/requirements.txt

# then the source (the shipped models come with it)
COPY models ./models
COPY server ./server
COPY recordings ./recordings
RUN /opt/bidil/bin/pip install ${PIP_EXTRA} --no-deps . \
    && useradd --system --uid 10001 --home-dir /home/bidil --create-home bidil \
    && mkdir -p /models /recordings && chown bidil /recordings
WORKDIR /home/bidil
USER bidil

EXPOSE 4567
VOLUME ["/recordings"]
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD python3 -c "import urllib.request, sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:4567/healthz', timeout=4).status == 200 else 1)"
ENTRYPOINT ["bidil-drive", "--host", "0.0.0.0"]
