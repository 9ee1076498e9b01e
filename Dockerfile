# One image for Roost's four services (aircraft, drone, guidance, gcs); docker-compose.yml picks the
# command and the endpoints. The Zenoh router is the upstream eclipse/zenoh image.
FROM python:3.11-slim
WORKDIR /roost
COPY pyproject.toml README.md ./
COPY roost ./roost
COPY sitl ./sitl
COPY guidance_service ./guidance_service
COPY gcs ./gcs
COPY harness ./harness
COPY scenarios ./scenarios
RUN pip install --no-cache-dir .
CMD ["roost", "--help"]
