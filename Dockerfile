# The havsim image: API (`havsim serve`) and worker (`havsim worker`) share it.
FROM python:3.11-slim

# Runtime libraries of the gmsh wheel (it links the X11/OpenGL stack even when run headless).
RUN apt-get update \
    && apt-get install -y --no-install-recommends libglu1-mesa libgl1 libxrender1 libxcursor1 libxfixes3 \
       libxext6 libxft2 libfontconfig1 libxinerama1 libx11-6 libgomp1 \
    && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 1000 havsim
WORKDIR /app
COPY pyproject.toml ./
COPY solver ./solver
COPY worker ./worker
COPY api ./api
RUN pip install --no-cache-dir .

USER havsim
ENV HAVSIM_DATA_DIR=/home/havsim/data \
    PYTHONUNBUFFERED=1
EXPOSE 8000
CMD ["havsim", "serve", "--host", "0.0.0.0", "--port", "8000"]
