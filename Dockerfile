# One image for Roost's services (recorder, aircraft, drone, guidance, gcs); docker-compose.yml picks
# the command and the endpoints. The Zenoh router is the upstream eclipse/zenoh image (docs/compose.md).
#
# BASE: python:3.11-slim by default; where Docker Hub cannot be reached, docker/base-from-debian makes
# roost-base:bookworm from Debian's packages (ROOST_BASE=roost-base:bookworm docker-compose build).
# Both give Python 3.11 as python3.
ARG BASE=python:3.11-slim
FROM ${BASE}

# A venv on both bases: Debian's own pip refuses to install into the system Python (PEP 668). PATH is
# spelled out because an imported base image (docker import) has none to extend.
ENV VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LANG=C.UTF-8 PYTHONUNBUFFERED=1 PIP_DISABLE_PIP_VERSION_CHECK=1

# Extra CA certificates (PEM files named *.crt in docker/ca-certificates/, none by default), e.g. the
# root of a proxy that intercepts TLS, join the system bundle, which pip is then told to trust (a venv's
# pip otherwise trusts only its own copy of certifi's).
COPY docker/ca-certificates/ /usr/local/share/ca-certificates/roost/
RUN update-ca-certificates >/dev/null && python3 -m venv "$VIRTUAL_ENV"
ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt

WORKDIR /roost
COPY pyproject.toml README.md ./
# The dependencies and the build backend in a layer of their own, from pyproject.toml's lists: a change
# to Roost's code rebuilds only the layers below, and installs without fetching the backend again.
RUN python3 -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb')); \
print(*p['build-system']['requires'], *p['project']['dependencies'], sep='\n')" > /tmp/requirements.txt \
    && pip install --no-cache-dir -r /tmp/requirements.txt && rm /tmp/requirements.txt
COPY roost ./roost
COPY sitl ./sitl
COPY guidance_service ./guidance_service
COPY gcs ./gcs
COPY harness ./harness
COPY scenarios ./scenarios
RUN pip install --no-cache-dir --no-deps --no-build-isolation .
# numba's kernels compiled into the image (its on-disk cache, beside the installed modules): one
# in-process mission of scenario 1 calls them all, so no container compiles them as it starts.
RUN cd / && python3 -c "from harness import closedloop; from roost import scenario; \
closedloop.run(scenario.load('/roost/scenarios/scenario1.yaml'))"
CMD ["roost", "--help"]
