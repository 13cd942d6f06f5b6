# agrefine: one image for every node (subsystems, coordinator, simulator, recorder).
# Build from the repository root:   docker build -f docker/Dockerfile -t agrefine .
# (docker/compose.yaml does this for you.) Same install steps as `./run setup`.
FROM python:3.11-slim-bookworm

ENV PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    # Never discover beyond this machine (agrefine's entry points default to it as well).
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

WORKDIR /app
RUN python -m venv "$VIRTUAL_ENV"

# Pinned run-time dependencies first (cached layer): the ros-jazzy-* wheels, numpy, scipy, ...
# (requirements-test.txt — pytest, colcon — is not installed in the image.)
COPY requirements.txt constraints.txt ./
RUN pip install --no-cache-dir -r requirements.txt -c constraints.txt

# The three packages, editable as in ./run setup, plus the problem files. The slim image has no C
# compiler, so agrefine_sim's optional compiled RK4 (sim/agrefine_sim/_rk4.c) is not built: numpy integrates.
COPY ros2_pkgs/ ros2_pkgs/
COPY sim/ sim/
COPY config/ config/
RUN pip install --no-cache-dir --no-deps -e ros2_pkgs/agrefine -e sim -e ros2_pkgs/agrefine_ros \
    && python -c "import rclpy, agrefine, agrefine_ros.rosenv"

# Runs (bags, logs, controller files) go to /app/runs; mount it as a volume. The nodes run as
# an unprivileged user (uid 1000; the mounted ./runs must be writable by it); ROS_HOME is its
# ~/.ros.
RUN useradd --create-home --uid 1000 --shell /usr/sbin/nologin agrefine \
    && mkdir -p /app/runs && chown agrefine:agrefine /app/runs
USER agrefine
VOLUME ["/app/runs"]
ENTRYPOINT ["agrefine"]
CMD ["--help"]
