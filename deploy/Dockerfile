# tells: one image with the three programs (tells-coordinator, tells-worker, tells).
#   docker build -f deploy/Dockerfile -t tells .
# Build stage: Debian bookworm with the -dev packages; the image's programs link gRPC,
# protobuf, abseil, OpenSSL, SQLite and yaml-cpp statically (-DTELLS_STATIC_DEPS=ON,
# cmake/StaticDeps.cmake; the build stage checks it), so the runtime stage installs only
# spdlog and fmt, cpp-httplib (with OpenSSL) for `tells dashboard`, gnuplot for `tells
# report`, a non-root user and tini as PID 1.

FROM debian:bookworm-slim AS build
ENV DEBIAN_FRONTEND=noninteractive
COPY deploy/install-deps.sh /tmp/install-deps.sh
RUN TELLS_DEPS_MINIMAL=1 sh /tmp/install-deps.sh && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cd client/dashboard/web && npm ci --omit=dev --no-audit --no-fund --loglevel=error
RUN cmake -S . -B /build -DCMAKE_BUILD_TYPE=Release -DTELLS_STATIC_DEPS=ON -DTELLS_BUILD_TESTS=OFF -DTELLS_BUILD_BENCH=OFF \
 && cmake --build /build -j"$(nproc)" \
 && cmake --install /build --prefix /opt/tells --strip \
 && if ldd /opt/tells/bin/tells-* | grep -E 'libgrpc|libprotobuf|libabsl|libsqlite3|libyaml-cpp|libssl|libcrypto' \
    || ldd /opt/tells/bin/tells | grep -E 'libgrpc|libprotobuf|libabsl|libsqlite3|libyaml-cpp'; then \
      echo "the programs link shared libraries the runtime stage does not install" >&2; exit 1; fi

FROM debian:bookworm-slim
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends \
      libspdlog1.10 libfmt9 libcpp-httplib0.11 gnuplot-nox tini ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --create-home --home-dir /home/tells tells \
 && mkdir -p /data /spool && chown tells:tells /data /spool
COPY --from=build /opt/tells/bin/ /usr/local/bin/
USER tells
WORKDIR /home/tells
ENV TELLS_COORDINATOR=coordinator:7070
EXPOSE 7070 8080
ENTRYPOINT ["/usr/bin/tini", "--"]
CMD ["tells-coordinator", "--listen", "0.0.0.0:7070", "--db", "/data/tells.db"]
