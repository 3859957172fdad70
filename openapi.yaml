openapi: 3.1.0
info:
  title: havsim
  description: 'Hand-arm vibration simulation service: submit a simulation request, poll the job, fetch
    the result document, pressure map, transmissibility and VTU model.'
  version: 0.1.0
paths:
  /v1/simulations:
    post:
      summary: Submit a simulation
      operationId: submit_v1_simulations_post
      security:
      - HTTPBearer: []
      parameters:
      - name: Idempotency-Key
        in: header
        required: false
        schema:
          anyOf:
          - type: string
            minLength: 1
            maxLength: 200
            pattern: ^[ -~]+$
          - type: 'null'
          description: Retries with the same key return the same job; printable ASCII (a structured-field
            string, RFC 8941)
          title: Idempotency-Key
        description: Retries with the same key return the same job; printable ASCII (a structured-field
          string, RFC 8941)
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/SimulationRequest'
      responses:
        '202':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
          headers:
            Location:
              description: The job's URL
              schema:
                type: string
            Idempotent-Replayed:
              description: '''true'' when this answers a retry with the same Idempotency-Key'
              schema:
                type: string
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: The request does not validate; `errors` names each field
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '200':
          description: Idempotent replay, or an identical request's stored result
          headers:
            Location:
              description: The job's URL
              schema:
                type: string
            Idempotent-Replayed:
              description: '''true'' when this answers a retry with the same Idempotency-Key'
              schema:
                type: string
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
        '409':
          description: The Idempotency-Key was used with another request
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: The body is larger than the service accepts
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: The body is not JSON
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    get:
      summary: List the caller's jobs, newest first
      operationId: list_jobs_v1_simulations_get
      security:
      - HTTPBearer: []
      parameters:
      - name: status
        in: query
        required: false
        schema:
          anyOf:
          - enum:
            - queued
            - running
            - succeeded
            - failed
            - cancelled
            type: string
          - type: 'null'
          description: Only jobs in this status
          title: Status
        description: Only jobs in this status
      - name: cursor
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: next_cursor of the previous page
          title: Cursor
        description: next_cursor of the previous page
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 100
          minimum: 1
          default: 20
          title: Limit
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobPage'
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: The request does not validate; `errors` names each field
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/simulations/{job_id}:
    get:
      summary: Job status, progress and timestamps
      operationId: get_job_v1_simulations__job_id__get
      security:
      - HTTPBearer: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: string
          title: Job Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No such job or batch of the caller's
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    delete:
      summary: Cancel a queued or running job, or delete a finished one
      operationId: delete_job_v1_simulations__job_id__delete
      security:
      - HTTPBearer: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: string
          title: Job Id
      responses:
        '204':
          description: Successful Response
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No such job or batch of the caller's
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '200':
          description: Cancelled (queued job), or unchanged
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
        '202':
          description: Running job flagged; the worker stops at its next check
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Job'
  /v1/simulations/{job_id}/result:
    get:
      summary: The whole result document
      operationId: get_result_v1_simulations__job_id__result_get
      security:
      - HTTPBearer: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: string
          title: Job Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SimulationResult'
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No such job or batch of the caller's
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: The job has not succeeded (yet)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/simulations/{job_id}/pressure-map:
    get:
      summary: Contact pressure on the unrolled handle
      operationId: get_pressure_map_v1_simulations__job_id__pressure_map_get
      security:
      - HTTPBearer: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: string
          title: Job Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PressureMap'
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No such job or batch of the caller's
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: The job has not succeeded (yet)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/simulations/{job_id}/transmissibility:
    get:
      summary: Transmissibility per output point (JSON or CSV)
      operationId: get_transmissibility_v1_simulations__job_id__transmissibility_get
      security:
      - HTTPBearer: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: string
          title: Job Id
      responses:
        '200':
          description: 'JSON; with Accept: text/csv one row per frequency, an attachment'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Transmissibility'
            text/csv:
              schema:
                type: string
          headers:
            Content-Disposition:
              description: attachment; the file name to save it as
              schema:
                type: string
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: The job has not succeeded (yet)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No such job, or its request had no harmonic step
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '406':
          description: Neither application/json nor text/csv is acceptable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/simulations/{job_id}/model.vtu:
    get:
      summary: The deformed model for ParaView (VTK XML unstructured grid)
      operationId: get_vtu_v1_simulations__job_id__model_vtu_get
      security:
      - HTTPBearer: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: string
          title: Job Id
      responses:
        '200':
          description: The VTU file, an attachment
          content:
            application/octet-stream:
              schema:
                type: string
                format: binary
          headers:
            Content-Disposition:
              description: attachment; the file name to save it as
              schema:
                type: string
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No such job or batch of the caller's
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: The job has not succeeded (yet)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/batches:
    post:
      summary: Submit many simulations at once
      operationId: submit_batch_v1_batches_post
      security:
      - HTTPBearer: []
      parameters:
      - name: Idempotency-Key
        in: header
        required: false
        schema:
          anyOf:
          - type: string
            minLength: 1
            maxLength: 200
            pattern: ^[ -~]+$
          - type: 'null'
          description: Retries with the same key return the same job; printable ASCII (a structured-field
            string, RFC 8941)
          title: Idempotency-Key
        description: Retries with the same key return the same job; printable ASCII (a structured-field
          string, RFC 8941)
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/BatchCreate'
      responses:
        '202':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Batch'
          headers:
            Location:
              description: The batch's URL
              schema:
                type: string
            Idempotent-Replayed:
              description: '''true'' when this answers a retry with the same Idempotency-Key'
              schema:
                type: string
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: The request does not validate; `errors` names each field
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '200':
          description: Idempotent replay
          headers:
            Location:
              description: The batch's URL
              schema:
                type: string
            Idempotent-Replayed:
              description: '''true'' when this answers a retry with the same Idempotency-Key'
              schema:
                type: string
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Batch'
        '409':
          description: The Idempotency-Key was used with another request
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: The body is larger than the service accepts
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: The body is not JSON
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/batches/{batch_id}:
    get:
      summary: A batch's jobs, reported together
      operationId: get_batch_v1_batches__batch_id__get
      security:
      - HTTPBearer: []
      parameters:
      - name: batch_id
        in: path
        required: true
        schema:
          type: string
          title: Batch Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Batch'
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No such job or batch of the caller's
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: The job store did not answer
          headers:
            Retry-After:
              description: Seconds to wait before sending again
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/presets:
    get:
      summary: Postures, parameter sets and output points
      operationId: presets_v1_presets_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Presets'
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - HTTPBearer: []
  /v1/parameter-sets/{name}:
    get:
      summary: A parameter set's values, sources and the range of each parameter
      operationId: parameter_set_v1_parameter_sets__name__get
      security:
      - HTTPBearer: []
      parameters:
      - name: name
        in: path
        required: true
        schema:
          type: string
          title: Name
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ParameterSetDetail'
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No parameter set of that name
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/exposure:
    post:
      summary: Daily exposure A(8) per ISO 5349-1 (synchronous)
      description: 'Body: an ExposureRequest as JSON, or one task''s measured time history as CSV (Content-Type:
        text/csv) with the task''s parameters as query parameters: duration_h (required), name, sampling_rate_hz
        (unless the file has a time column), sensor_euler_deg=ALPHA,BETA,GAMMA, lowest_band_hz, highest_band_hz,
        and x_column, y_column, z_column, time_column for header names that are not recognised (docs/exposure.md).'
      operationId: exposure_v1_exposure_post
      security:
      - HTTPBearer: []
      parameters:
      - name: name
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'text/csv only: task name (default ''task'')'
          title: Name
        description: 'text/csv only: task name (default ''task'')'
      - name: duration_h
        in: query
        required: false
        schema:
          anyOf:
          - type: number
          - type: 'null'
          description: 'text/csv only: the task''s daily exposure time, h (required)'
          title: Duration H
        description: 'text/csv only: the task''s daily exposure time, h (required)'
      - name: sampling_rate_hz
        in: query
        required: false
        schema:
          anyOf:
          - type: number
          - type: 'null'
          description: 'text/csv only: Hz; default: from the file''s time column'
          title: Sampling Rate Hz
        description: 'text/csv only: Hz; default: from the file''s time column'
      - name: sensor_euler_deg
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'text/csv only: sensor angles ALPHA,BETA,GAMMA, deg, Eq. (4)'
          title: Sensor Euler Deg
        description: 'text/csv only: sensor angles ALPHA,BETA,GAMMA, deg, Eq. (4)'
      - name: lowest_band_hz
        in: query
        required: false
        schema:
          anyOf:
          - type: number
          - type: 'null'
          description: 'text/csv only: lowest band, <= 6.3 (default)'
          title: Lowest Band Hz
        description: 'text/csv only: lowest band, <= 6.3 (default)'
      - name: highest_band_hz
        in: query
        required: false
        schema:
          anyOf:
          - type: number
          - type: 'null'
          description: 'text/csv only: highest band, >= 1250 (default)'
          title: Highest Band Hz
        description: 'text/csv only: highest band, >= 1250 (default)'
      - name: x_column
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'text/csv only: header of the x column, if unrecognised'
          title: X Column
        description: 'text/csv only: header of the x column, if unrecognised'
      - name: y_column
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'text/csv only: header of the y column, if unrecognised'
          title: Y Column
        description: 'text/csv only: header of the y column, if unrecognised'
      - name: z_column
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'text/csv only: header of the z column, if unrecognised'
          title: Z Column
        description: 'text/csv only: header of the z column, if unrecognised'
      - name: time_column
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: 'text/csv only: header of the time column, if unrecognised'
          title: Time Column
        description: 'text/csv only: header of the time column, if unrecognised'
      responses:
        '200':
          description: 'The assessment; with Accept: text/csv the band tables, an attachment'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExposureResult'
            text/csv:
              schema:
                type: string
          headers:
            Content-Disposition:
              description: attachment; the file name to save it as
              schema:
                type: string
        '401':
          description: No or an unknown API key
          headers:
            WWW-Authenticate:
              description: 'The scheme to authenticate with: Bearer'
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: The request does not validate; `errors` names each field
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '406':
          description: Neither application/json nor text/csv is acceptable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: The body is larger than the service accepts
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: The body is neither JSON nor CSV
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ExposureRequest'
          text/csv:
            schema:
              type: string
            example: 'time [s],x [m/s^2],y [m/s^2],z [m/s^2]

              0.00000,0.12,-0.40,9.87

              0.00025,0.98,-1.02,10.31

              '
  /healthz:
    get:
      summary: The API process is up
      operationId: healthz_healthz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /readyz:
    get:
      summary: Store and broker reachable, a worker alive
      operationId: readyz_readyz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Readiness'
        '503':
          description: Store or broker unreachable, or no live worker
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
components:
  schemas:
    BandTable:
      properties:
        nominal_hz:
          items:
            type: number
          type: array
          title: Nominal Hz
        exact_centre_hz:
          items:
            type: number
          type: array
          title: Exact Centre Hz
        wh_factor:
          items:
            type: number
          type: array
          title: Wh Factor
          description: '|Wh| at the exact centre (ISO 8041-1 Annex B)'
        unweighted_x_m_s2:
          items:
            type: number
          type: array
          title: Unweighted X M S2
        unweighted_y_m_s2:
          items:
            type: number
          type: array
          title: Unweighted Y M S2
        unweighted_z_m_s2:
          items:
            type: number
          type: array
          title: Unweighted Z M S2
        weighted_x_m_s2:
          items:
            type: number
          type: array
          title: Weighted X M S2
        weighted_y_m_s2:
          items:
            type: number
          type: array
          title: Weighted Y M S2
        weighted_z_m_s2:
          items:
            type: number
          type: array
          title: Weighted Z M S2
      additionalProperties: false
      type: object
      required:
      - nominal_hz
      - exact_centre_hz
      - wh_factor
      - unweighted_x_m_s2
      - unweighted_y_m_s2
      - unweighted_z_m_s2
      - weighted_x_m_s2
      - weighted_y_m_s2
      - weighted_z_m_s2
      title: BandTable
      description: The bands behind a task's figures, in handle (basicentric) axes, r.m.s. m/s^2.
    Batch:
      properties:
        id:
          type: string
          title: Id
        created_at:
          type: string
          format: date-time
          title: Created At
        status:
          type: string
          enum:
          - in_progress
          - completed
          title: Status
          description: completed when every job has finished
        counts:
          additionalProperties:
            type: integer
          type: object
          title: Counts
          description: Jobs per status; 'deleted' counts jobs removed since
        jobs:
          items:
            $ref: '#/components/schemas/Job'
          type: array
          title: Jobs
      type: object
      required:
      - id
      - created_at
      - status
      - counts
      - jobs
      title: Batch
    BatchCreate:
      properties:
        requests:
          items:
            $ref: '#/components/schemas/SimulationRequest'
          type: array
          maxItems: 100
          minItems: 1
          title: Requests
      additionalProperties: false
      type: object
      required:
      - requests
      title: BatchCreate
      description: Many simulation requests submitted together (a grip-force sweep, say).
    EulerAnglesDeg:
      additionalProperties: false
      description: 'Sensor orientation, Eq. (4): R = Rx(alpha) Ry(beta) Rz(gamma), degrees.'
      properties:
        alpha:
          default: 0.0
          maximum: 180.0
          minimum: -180.0
          title: Alpha
          type: number
        beta:
          default: 0.0
          maximum: 180.0
          minimum: -180.0
          title: Beta
          type: number
        gamma:
          default: 0.0
          maximum: 180.0
          minimum: -180.0
          title: Gamma
          type: number
      title: EulerAnglesDeg
      type: object
    ExposureResult:
      properties:
        standard:
          type: string
          title: Standard
          default: ISO 5349-1:2001 quantities (Wh per ISO 8041-1:2017 Table 3); action and limit values
            of Directive 2002/44/EC
        tasks:
          items:
            $ref: '#/components/schemas/TaskResult'
          type: array
          title: Tasks
        total_duration_h:
          type: number
          title: Total Duration H
        a8_m_s2:
          type: number
          title: A8 M S2
          description: Daily exposure A(8) = sqrt(sum a_hv,i^2 T_i / 8 h), ISO 5349-1 Eq. (3)
        action_value_m_s2:
          type: number
          title: Action Value M S2
          default: 2.5
        limit_value_m_s2:
          type: number
          title: Limit Value M S2
          default: 5.0
        assessment:
          type: string
          enum:
          - below action value
          - at or above action value
          - above limit value
          title: Assessment
        vwf_years_to_10_percent:
          anyOf:
          - type: number
          - type: 'null'
          title: Vwf Years To 10 Percent
          description: 'ISO 5349-1 Annex C Eq. (C.1): D_y = 31.8 A(8)^-1.06 years of exposure to 10 %
            prevalence of vibration white finger; null if A(8) = 0'
        notes:
          items:
            type: string
          type: array
          title: Notes
      additionalProperties: false
      type: object
      required:
      - tasks
      - total_duration_h
      - a8_m_s2
      - assessment
      - vwf_years_to_10_percent
      - notes
      title: ExposureResult
      description: Daily exposure A(8) and its parts; the figures are ISO 5349-1 quantities.
    FingerContact:
      properties:
        contact_force_n:
          type: number
          title: Contact Force N
          description: Total normal contact force on the handle
        max_pressure_kpa:
          type: number
          title: Max Pressure Kpa
          description: Largest contact pressure of a skin face (the pressure is constant over each face,
            from its mean gap)
        sensor_peak_pressure_kpa:
          type: number
          title: Sensor Peak Pressure Kpa
          description: 'Largest mean contact pressure over a disc of pressure_sensor_diameter_mm on the
            skin: what a pressure sensor of that size reads; converges with the mesh'
        contact_area_mm2:
          type: number
          title: Contact Area Mm2
        joint_moments_n_m:
          anyOf:
          - $ref: '#/components/schemas/JointMoments'
          - type: 'null'
          description: Four fingers only
      additionalProperties: false
      type: object
      required:
      - contact_force_n
      - max_pressure_kpa
      - sensor_peak_pressure_kpa
      - contact_area_mm2
      title: FingerContact
    GripResult:
      properties:
        converged:
          type: boolean
          title: Converged
        grip_force_n:
          type: number
          title: Grip Force N
          description: Achieved total normal contact force of the four fingers
        requested_grip_force_n:
          type: number
          title: Requested Grip Force N
        fingers:
          additionalProperties:
            $ref: '#/components/schemas/FingerContact'
          type: object
          title: Fingers
          description: thumb, index, middle, ring, little, palm
        pressure_map:
          $ref: '#/components/schemas/PressureMap'
        pressure_sensor_diameter_mm:
          type: number
          title: Pressure Sensor Diameter Mm
          description: Disc of every sensor_peak_pressure_kpa
        peak_log_strain:
          additionalProperties:
            type: number
          type: object
          title: Peak Log Strain
          description: Peak principal logarithmic strain per region
        newton_iterations:
          type: integer
          title: Newton Iterations
          description: Every Newton iteration of the grip, those of attempts that were cut back included
            (load_steps count the accepted attempts)
        load_steps:
          items:
            $ref: '#/components/schemas/StepLog'
          type: array
          title: Load Steps
        convergence_criteria:
          additionalProperties:
            type: number
          type: object
          title: Convergence Criteria
        contact_converged:
          type: boolean
          title: Contact Converged
          description: The contact constraint met convergence_criteria.augment_tol_relative; when false,
            the pressures are not converged (docs/grip.md)
        augmentation_change_relative:
          type: number
          title: Augmentation Change Relative
          description: Largest change the next augmented-Lagrangian update would make to a contact pressure,
            over the peak pressure
        contact_penetration_um:
          type: number
          title: Contact Penetration Um
          description: Largest mean penetration of a skin face into the handle at the reported state (what
            the contact penalty leaves)
      additionalProperties: false
      type: object
      required:
      - converged
      - grip_force_n
      - requested_grip_force_n
      - fingers
      - pressure_map
      - pressure_sensor_diameter_mm
      - peak_log_strain
      - newton_iterations
      - load_steps
      - convergence_criteria
      - contact_converged
      - augmentation_change_relative
      - contact_penetration_um
      title: GripResult
    HandSize:
      properties:
        hand_length_mm:
          type: number
          maximum: 225.0
          minimum: 160.0
          title: Hand Length Mm
          default: 193.3
        hand_breadth_mm:
          type: number
          maximum: 105.0
          minimum: 70.0
          title: Hand Breadth Mm
          description: Hand breadth. Broad, short hands (e.g. 160 x 100 or 105 mm) whose thumb metacarpal
            cannot reach the handle are refused naming this field
          default: 88.3
      additionalProperties: false
      type: object
      title: HandSize
      description: Hand anthropometry; defaults are the ANSUR II (2012) adult male means (MODEL.md appendix).
    Handle:
      properties:
        diameter_mm:
          type: number
          maximum: 60.0
          minimum: 25.0
          title: Diameter Mm
          description: 'Handle diameter (ISO 10819: 40 mm). Long hands do not fit the thinnest handles
            (their fingertips would reach the thumb or the palm; e.g. a 225 x 88.3 mm hand needs more
            than 30 mm): refused naming this field'
          default: 40.0
        length_mm:
          type: number
          maximum: 300.0
          minimum: 100.0
          title: Length Mm
          description: 'Handle length (ISO 10819: 150 mm). It must be at least the hand''s extent along
            the handle, which grows with the hand breadth (105.4 mm for the default hand, 84 to 125 mm
            over the accepted hands); a shorter handle is refused naming this field and the length needed'
          default: 150.0
      additionalProperties: false
      type: object
      title: Handle
      description: Cylindrical handle, both ends fixed (rigid analytic cylinder, MODEL.md 1).
    Harmonic:
      properties:
        acceleration_m_s2:
          type: number
          maximum: 500.0
          exclusiveMinimum: 0.0
          title: Acceleration M S2
          description: Base acceleration per axis
          default: 16.0
        frequencies_hz:
          anyOf:
          - items:
              type: number
            type: array
            maxItems: 2000
            minItems: 1
          - type: 'null'
          title: Frequencies Hz
          description: 'Default: 1 to 500 Hz in 1 Hz steps'
        method:
          type: string
          enum:
          - reduced
          - direct
          title: Method
          default: reduced
        measured_spectrum:
          anyOf:
          - $ref: '#/components/schemas/MeasuredSpectrum'
          - type: 'null'
        output_points:
          items:
            type: string
          type: array
          title: Output Points
      additionalProperties: false
      type: object
      title: Harmonic
      description: Steady-state harmonic step about the gripped state (MODEL.md 4.2).
    HarmonicPoint:
      properties:
        landmark:
          type: string
          title: Landmark
        position_mm:
          items:
            type: number
          type: array
          title: Position Mm
        transmissibility:
          $ref: '#/components/schemas/PointTransmissibility'
          description: Same-axis magnitudes |A_i|/|A_h| (Eq. 3) and rss
        phase_deg:
          $ref: '#/components/schemas/PointTransmissibility'
          description: Same-axis phases; rss entry is 0
        transfer_real:
          items:
            items:
              items:
                type: number
              type: array
            type: array
          type: array
          title: Transfer Real
          description: '[frequency][response axis][excitation axis]'
        transfer_imag:
          items:
            items:
              items:
                type: number
              type: array
            type: array
          type: array
          title: Transfer Imag
      additionalProperties: false
      type: object
      required:
      - landmark
      - position_mm
      - transmissibility
      - phase_deg
      - transfer_real
      - transfer_imag
      title: HarmonicPoint
    HarmonicResult:
      properties:
        frequencies_hz:
          items:
            type: number
          type: array
          title: Frequencies Hz
        acceleration_m_s2:
          type: number
          title: Acceleration M S2
        points:
          additionalProperties:
            $ref: '#/components/schemas/HarmonicPoint'
          type: object
          title: Points
        accuracy:
          $ref: '#/components/schemas/SweepAccuracy'
        measured:
          anyOf:
          - $ref: '#/components/schemas/MeasuredResponse'
          - type: 'null'
      additionalProperties: false
      type: object
      required:
      - frequencies_hz
      - acceleration_m_s2
      - points
      - accuracy
      title: HarmonicResult
    Health:
      properties:
        status:
          type: string
          const: ok
          title: Status
      type: object
      required:
      - status
      title: Health
    Job:
      properties:
        id:
          type: string
          title: Id
        status:
          type: string
          enum:
          - queued
          - running
          - succeeded
          - failed
          - cancelled
          title: Status
        stage:
          anyOf:
          - type: string
          - type: 'null'
          title: Stage
          description: 'Solver stage while running: mesh, grip, post, harmonic, export'
        fraction:
          anyOf:
          - type: number
          - type: 'null'
          title: Fraction
          description: Fraction of the current stage done, 0..1
        attempts:
          type: integer
          title: Attempts
        cancel_requested:
          type: boolean
          title: Cancel Requested
        created_at:
          type: string
          format: date-time
          title: Created At
        updated_at:
          type: string
          format: date-time
          title: Updated At
        started_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Started At
        finished_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Finished At
        error:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Error
          description: RFC 9457 problem object when failed or cancelled
        model_version:
          type: string
          title: Model Version
        batch_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Batch Id
        deduplicated:
          type: boolean
          title: Deduplicated
          description: True when an identical earlier request's stored result answers this one
          default: false
        request:
          anyOf:
          - $ref: '#/components/schemas/SimulationRequest'
          - additionalProperties: true
            type: object
          title: Request
          description: The request as submitted; the stored document as it is when it no longer validates
            against this version of the service (a parameter set since retired, say)
        links:
          additionalProperties:
            type: string
          type: object
          title: Links
      type: object
      required:
      - id
      - status
      - stage
      - fraction
      - attempts
      - cancel_requested
      - created_at
      - updated_at
      - started_at
      - finished_at
      - error
      - model_version
      - batch_id
      - request
      - links
      title: Job
      description: 'A simulation job: its state, progress while running, and where its results are.'
    JobPage:
      properties:
        items:
          items:
            $ref: '#/components/schemas/Job'
          type: array
          title: Items
        next_cursor:
          anyOf:
          - type: string
          - type: 'null'
          title: Next Cursor
          description: Pass as ?cursor= for the next (older) page; null on the last
      type: object
      required:
      - items
      - next_cursor
      title: JobPage
    JointMoments:
      properties:
        dip:
          type: number
          title: Dip
        pip:
          type: number
          title: Pip
        mcp:
          type: number
          title: Mcp
      additionalProperties: false
      type: object
      required:
      - dip
      - pip
      - mcp
      title: JointMoments
      description: Flexion moments that force control applied at one finger's joints (MODEL.md 4.1).
    Materials:
      properties:
        parameter_set:
          type: string
          title: Parameter Set
          description: Name of a shipped parameter set
          default: havsim2026_pressure
        overrides:
          additionalProperties:
            type: number
          type: object
          title: Overrides
          description: Parameter values replacing the set's, each named with its unit (e.g. skin_e_mpa)
            and within its physical range; a value outside it (often one in another unit) is refused naming
            the parameter and the bound
      additionalProperties: false
      type: object
      title: Materials
      description: A named parameter set (Table 2) with per-parameter overrides in the set's own units.
    MeasuredResponse:
      properties:
        frequencies_hz:
          items:
            type: number
          type: array
          title: Frequencies Hz
        excitation_m_s2:
          additionalProperties:
            items:
              type: number
            type: array
          type: object
          title: Excitation M S2
        response_m_s2:
          additionalProperties:
            additionalProperties:
              items:
                type: number
              type: array
            type: object
          type: object
          title: Response M S2
          description: 'Acceleration amplitude at each output point, m/s^2: point -> x, y, z, rss'
      additionalProperties: false
      type: object
      required:
      - frequencies_hz
      - excitation_m_s2
      - response_m_s2
      title: MeasuredResponse
      description: Response to a measured handle spectrum (in model axes, Eq. (4)), per point.
    MeasuredSpectrum:
      properties:
        frequencies_hz:
          items:
            type: number
          type: array
          maxItems: 2000
          minItems: 1
          title: Frequencies Hz
        x_m_s2:
          items:
            type: number
            maximum: 10000.0
            minimum: -10000.0
          type: array
          title: X M S2
        y_m_s2:
          items:
            type: number
            maximum: 10000.0
            minimum: -10000.0
          type: array
          title: Y M S2
        z_m_s2:
          items:
            type: number
            maximum: 10000.0
            minimum: -10000.0
          type: array
          title: Z M S2
        sensor_euler_deg:
          $ref: '#/components/schemas/EulerAnglesDeg'
      additionalProperties: false
      type: object
      required:
      - frequencies_hz
      - x_m_s2
      - y_m_s2
      - z_m_s2
      title: MeasuredSpectrum
      description: Handle acceleration spectrum as measured by a tri-axial sensor, in sensor axes.
    MeshSpec:
      properties:
        resolution:
          type: string
          enum:
          - coarse
          - default
          - fine
          title: Resolution
          default: default
      additionalProperties: false
      type: object
      title: MeshSpec
    ParameterSetDetail:
      properties:
        name:
          type: string
          title: Name
        version:
          type: string
          title: Version
        description:
          type: string
          title: Description
        sources:
          additionalProperties:
            type: string
          type: object
          title: Sources
          description: Where the values come from, by parameter or group
        parameters:
          additionalProperties:
            type: number
          type: object
          title: Parameters
          description: Every parameter's value, in the unit its name states
        ranges:
          additionalProperties:
            additionalProperties:
              type: number
            type: object
          type: object
          title: Ranges
          description: Each parameter's physical range as bounds by kind (ge, gt, le, lt); an override
            outside it is refused
      type: object
      required:
      - name
      - version
      - description
      - sources
      - parameters
      - ranges
      title: ParameterSetDetail
      description: 'A shipped parameter set whole: what ``materials.overrides`` may change, and within
        what.'
    ParameterSetInfo:
      properties:
        name:
          type: string
          title: Name
        version:
          type: string
          title: Version
        description:
          type: string
          title: Description
      type: object
      required:
      - name
      - version
      - description
      title: ParameterSetInfo
    PointTransmissibility:
      properties:
        x:
          items:
            type: number
          type: array
          title: X
        y:
          items:
            type: number
          type: array
          title: Y
        z:
          items:
            type: number
          type: array
          title: Z
        rss:
          items:
            type: number
          type: array
          title: Rss
      additionalProperties: false
      type: object
      required:
      - x
      - y
      - z
      - rss
      title: PointTransmissibility
    Posture:
      properties:
        preset:
          type: string
          const: iso10819
          title: Preset
          default: iso10819
        elbow_flexion_deg:
          type: number
          maximum: 120.0
          minimum: 60.0
          title: Elbow Flexion Deg
          default: 90.0
        wrist_flexion_deg:
          type: number
          maximum: 30.0
          minimum: -30.0
          title: Wrist Flexion Deg
          description: + = palmar flexion
          default: 0.0
        wrist_deviation_deg:
          type: number
          maximum: 20.0
          minimum: -20.0
          title: Wrist Deviation Deg
          description: + = ulnar deviation
          default: 0.0
        shoulder_abduction_deg:
          type: number
          maximum: 45.0
          minimum: 0.0
          title: Shoulder Abduction Deg
          default: 0.0
      additionalProperties: false
      type: object
      title: Posture
      description: 'Arm posture. ``iso10819``: elbow 90 deg, forearm perpendicular to the handle, wrist

        neutral, upper arm hanging. The finger joint angles follow from wrapping the handle.'
    Presets:
      properties:
        model_version:
          type: string
          title: Model Version
        postures:
          items:
            type: string
          type: array
          title: Postures
        parameter_sets:
          items:
            $ref: '#/components/schemas/ParameterSetInfo'
          type: array
          title: Parameter Sets
        output_points:
          items:
            type: string
          type: array
          title: Output Points
          description: The eight points a harmonic step reports by default
        landmarks:
          items:
            type: string
          type: array
          title: Landmarks
          description: Every point harmonic.output_points may name
        mesh_resolutions:
          items:
            type: string
          type: array
          title: Mesh Resolutions
        analyses:
          items:
            type: string
          type: array
          title: Analyses
        max_frequencies:
          type: integer
          title: Max Frequencies
        max_batch_size:
          type: integer
          title: Max Batch Size
      type: object
      required:
      - model_version
      - postures
      - parameter_sets
      - output_points
      - landmarks
      - mesh_resolutions
      - analyses
      - max_frequencies
      - max_batch_size
      title: Presets
    PressureMap:
      properties:
        theta_deg:
          items:
            type: number
          type: array
          title: Theta Deg
        y_mm:
          items:
            type: number
          type: array
          title: Y Mm
        pressure_kpa:
          items:
            items:
              type: number
            type: array
          type: array
          title: Pressure Kpa
      additionalProperties: false
      type: object
      required:
      - theta_deg
      - y_mm
      - pressure_kpa
      title: PressureMap
      description: 'Contact pressure on the unrolled handle surface: rows are y_mm, columns theta_deg.'
    Provenance:
      properties:
        model_version:
          type: string
          title: Model Version
        parameter_set:
          type: string
          title: Parameter Set
        parameter_set_version:
          type: string
          title: Parameter Set Version
        parameters:
          additionalProperties:
            type: number
          type: object
          title: Parameters
        mesh_resolution:
          type: string
          title: Mesh Resolution
        node_count:
          type: integer
          title: Node Count
        element_count:
          type: integer
          title: Element Count
          description: Quadratic tetrahedra of the soft tissue (the skin's triangles, which the VTU and
            the deck also hold, not counted)
        dof_count:
          type: integer
          title: Dof Count
        timings_s:
          additionalProperties:
            type: number
          type: object
          title: Timings S
      additionalProperties: false
      type: object
      required:
      - model_version
      - parameter_set
      - parameter_set_version
      - parameters
      - mesh_resolution
      - node_count
      - element_count
      - dof_count
      - timings_s
      title: Provenance
    Readiness:
      properties:
        status:
          type: string
          const: ready
          title: Status
        store:
          type: string
          title: Store
        broker:
          type: string
          title: Broker
        workers:
          type: integer
          title: Workers
          description: Workers whose heartbeat is recent
      type: object
      required:
      - status
      - store
      - broker
      - workers
      title: Readiness
    SimulationRequest:
      properties:
        grip_force_n:
          type: number
          maximum: 200.0
          exclusiveMinimum: 0.0
          title: Grip Force N
          description: Requested total finger grip force
        handle:
          $ref: '#/components/schemas/Handle'
        hand:
          $ref: '#/components/schemas/HandSize'
        posture:
          $ref: '#/components/schemas/Posture'
        materials:
          $ref: '#/components/schemas/Materials'
        mesh:
          $ref: '#/components/schemas/MeshSpec'
        pressure_sensor_diameter_mm:
          type: number
          maximum: 20.0
          minimum: 1.0
          title: Pressure Sensor Diameter Mm
          description: Diameter of the disc over which sensor_peak_pressure_kpa averages the contact pressure,
            as a pressure sensor of that size reads it (docs/grip.md)
          default: 6.0
        analyses:
          items:
            type: string
            enum:
            - grip
            - harmonic
          type: array
          minItems: 1
          title: Analyses
        harmonic:
          $ref: '#/components/schemas/Harmonic'
      additionalProperties: false
      type: object
      required:
      - grip_force_n
      title: SimulationRequest
      description: Everything that defines one simulation.
    SimulationResult:
      properties:
        request:
          $ref: '#/components/schemas/SimulationRequest'
        provenance:
          $ref: '#/components/schemas/Provenance'
        grip:
          anyOf:
          - $ref: '#/components/schemas/GripResult'
          - type: 'null'
        harmonic:
          anyOf:
          - $ref: '#/components/schemas/HarmonicResult'
          - type: 'null'
      additionalProperties: false
      type: object
      required:
      - request
      - provenance
      title: SimulationResult
    StepLog:
      properties:
        load_factor:
          type: number
          title: Load Factor
        iterations:
          type: integer
          title: Iterations
          description: Newton iterations of the step's accepted attempt
        residual_norm:
          type: number
          title: Residual Norm
          description: 'Largest residual entry at the accepted state: N on force dofs, N m on bone rotations'
        cutbacks:
          type: integer
          title: Cutbacks
          default: 0
      additionalProperties: false
      type: object
      required:
      - load_factor
      - iterations
      - residual_norm
      title: StepLog
    SweepAccuracy:
      properties:
        method:
          type: string
          enum:
          - reduced
          - direct
          title: Method
        basis_size:
          type: integer
          title: Basis Size
        check_frequencies_hz:
          items:
            type: number
          type: array
          title: Check Frequencies Hz
        max_relative_error:
          type: number
          title: Max Relative Error
        tolerance:
          type: number
          title: Tolerance
        fell_back_to_direct:
          type: boolean
          title: Fell Back To Direct
      additionalProperties: false
      type: object
      required:
      - method
      - basis_size
      - check_frequencies_hz
      - max_relative_error
      - tolerance
      - fell_back_to_direct
      title: SweepAccuracy
    TaskResult:
      properties:
        name:
          type: string
          title: Name
        duration_h:
          type: number
          title: Duration H
        input_kind:
          type: string
          enum:
          - time_history
          - spectrum
          - third_octave
          title: Input Kind
        method:
          type: string
          title: Method
          description: How a_hw was obtained
        a_hwx_m_s2:
          type: number
          title: A Hwx M S2
          description: Frequency-weighted r.m.s., x_h (ISO 5349-1 Eq. (A.1))
        a_hwy_m_s2:
          type: number
          title: A Hwy M S2
        a_hwz_m_s2:
          type: number
          title: A Hwz M S2
        a_hv_m_s2:
          type: number
          title: A Hv M S2
          description: Vibration total value, ISO 5349-1 Eq. (1)
        a_hv_band_sum_m_s2:
          type: number
          title: A Hv Band Sum M S2
          description: a_hv from the band table's weighted values; equals a_hv for spectra and bands,
            a cross-check for time histories
        wh_filter_max_error:
          anyOf:
          - type: number
          - type: 'null'
          title: Wh Filter Max Error
          description: 'Time histories: largest relative error of the digital Wh filter against |Wh(f)|,
            1-1250 Hz, at this sampling rate'
        partial_a8_m_s2:
          type: number
          title: Partial A8 M S2
          description: a_hv sqrt(T/8 h), ISO 5349-1 Eq. (3) term
        time_to_action_value_h:
          anyOf:
          - type: number
          - type: 'null'
          title: Time To Action Value H
          description: 'Daily time at a_hv to reach A(8) = 2.5 m/s^2: 8 h (2.5/a_hv)^2; null if a_hv =
            0'
        time_to_limit_value_h:
          anyOf:
          - type: number
          - type: 'null'
          title: Time To Limit Value H
          description: Daily time at a_hv to reach A(8) = 5 m/s^2; null if a_hv = 0
        sensor_rotated:
          type: boolean
          title: Sensor Rotated
          description: Sensor axes turned into handle axes with Eq. (4)
        bands:
          $ref: '#/components/schemas/BandTable'
      additionalProperties: false
      type: object
      required:
      - name
      - duration_h
      - input_kind
      - method
      - a_hwx_m_s2
      - a_hwy_m_s2
      - a_hwz_m_s2
      - a_hv_m_s2
      - a_hv_band_sum_m_s2
      - partial_a8_m_s2
      - time_to_action_value_h
      - time_to_limit_value_h
      - sensor_rotated
      - bands
      title: TaskResult
    Transmissibility:
      properties:
        frequencies_hz:
          items:
            type: number
          type: array
          title: Frequencies Hz
        acceleration_m_s2:
          type: number
          title: Acceleration M S2
          description: The handle's base acceleration per axis, m/s^2
        points:
          additionalProperties:
            $ref: '#/components/schemas/PointTransmissibility'
          type: object
          title: Points
          description: Same-axis magnitudes |A_i|/|A_h| and rss, per output point
        phase_deg:
          additionalProperties:
            $ref: '#/components/schemas/PointTransmissibility'
          type: object
          title: Phase Deg
          description: Same-axis phases per output point; rss is 0
      type: object
      required:
      - frequencies_hz
      - acceleration_m_s2
      - points
      - phase_deg
      title: Transmissibility
      description: 'The harmonic step''s transmissibility per output point: what ``/transmissibility``
        serves as JSON.'
    Spectrum:
      additionalProperties: false
      description: 'Narrowband spectrum: r.m.s. acceleration per line and axis, m/s^2, in sensor axes.'
      properties:
        frequencies_hz:
          items:
            type: number
          maxItems: 200000
          minItems: 1
          title: Frequencies Hz
          type: array
        x_m_s2:
          items:
            minimum: 0.0
            type: number
          maxItems: 200000
          title: X M S2
          type: array
        y_m_s2:
          items:
            minimum: 0.0
            type: number
          maxItems: 200000
          title: Y M S2
          type: array
        z_m_s2:
          items:
            minimum: 0.0
            type: number
          maxItems: 200000
          title: Z M S2
          type: array
      required:
      - frequencies_hz
      - x_m_s2
      - y_m_s2
      - z_m_s2
      title: Spectrum
      type: object
    Task:
      additionalProperties: false
      description: 'One task of the working day: its daily exposure time and the handle''s vibration.'
      properties:
        name:
          maxLength: 100
          minLength: 1
          title: Name
          type: string
        duration_h:
          description: Daily exposure time of the task
          exclusiveMinimum: 0.0
          maximum: 24.0
          title: Duration H
          type: number
        time_history:
          anyOf:
          - $ref: '#/components/schemas/TimeHistory'
          - type: 'null'
          default: null
        spectrum:
          anyOf:
          - $ref: '#/components/schemas/Spectrum'
          - type: 'null'
          default: null
        third_octave:
          anyOf:
          - $ref: '#/components/schemas/ThirdOctave'
          - type: 'null'
          default: null
        sensor_euler_deg:
          anyOf:
          - $ref: '#/components/schemas/EulerAnglesDeg'
          - type: 'null'
          default: null
          description: 'Sensor orientation, Eq. (4); omitted: sensor axes are the handle''s basicentric
            axes'
      required:
      - name
      - duration_h
      title: Task
      type: object
    ThirdOctave:
      additionalProperties: false
      description: One-third-octave band r.m.s. acceleration per axis, m/s^2, in sensor axes.
      properties:
        band_centres_hz:
          items:
            type: number
          maxItems: 54
          minItems: 1
          title: Band Centres Hz
          type: array
        x_m_s2:
          items:
            minimum: 0.0
            type: number
          title: X M S2
          type: array
        y_m_s2:
          items:
            minimum: 0.0
            type: number
          title: Y M S2
          type: array
        z_m_s2:
          items:
            minimum: 0.0
            type: number
          title: Z M S2
          type: array
      required:
      - band_centres_hz
      - x_m_s2
      - y_m_s2
      - z_m_s2
      title: ThirdOctave
      type: object
    TimeHistory:
      additionalProperties: false
      description: 'Acceleration samples per axis, m/s^2, uniformly sampled, in sensor axes; each axis
        is

        held as a float64 array (n,) (:data:`Samples`), given as a JSON list or an array.


        Fields are declared in the order their cross-checks need: each validator sees the fields

        before it, so every error is reported at the field it concerns.'
      properties:
        lowest_band_hz:
          default: 6.3
          description: Centre of the lowest band of the band table; at most 6.3 Hz (the ISO 5349-1 range)
          title: Lowest Band Hz
          type: number
        highest_band_hz:
          default: 1250.0
          description: Centre of the highest band of the band table; at least 1250 Hz
          title: Highest Band Hz
          type: number
        sampling_rate_hz:
          exclusiveMinimum: 0.0
          maximum: 200000.0
          title: Sampling Rate Hz
          type: number
        x_m_s2:
          items:
            type: number
          maxItems: 1200000
          minItems: 2
          title: X M S2
          type: array
        y_m_s2:
          items:
            type: number
          maxItems: 1200000
          minItems: 2
          title: Y M S2
          type: array
        z_m_s2:
          items:
            type: number
          maxItems: 1200000
          minItems: 2
          title: Z M S2
          type: array
      required:
      - sampling_rate_hz
      - x_m_s2
      - y_m_s2
      - z_m_s2
      title: TimeHistory
      type: object
    ExposureRequest:
      additionalProperties: false
      description: A working day of hand-arm vibration exposure.
      properties:
        tasks:
          items:
            $ref: '#/components/schemas/Task'
          maxItems: 50
          minItems: 1
          title: Tasks
          type: array
      required:
      - tasks
      title: ExposureRequest
      type: object
    FieldError:
      properties:
        field:
          description: Dotted path of the offending field, e.g. harmonic.frequencies_hz
          title: Field
          type: string
        loc:
          items:
            anyOf:
            - type: string
            - type: integer
          title: Loc
          type: array
        message:
          title: Message
          type: string
        error_type:
          title: Error Type
          type: string
        bound:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          default: null
          description: 'The violated constraint, e.g. {''gt'': 0.0}'
          title: Bound
      required:
      - field
      - loc
      - message
      - error_type
      title: FieldError
      type: object
    Problem:
      additionalProperties: true
      description: RFC 9457 problem details; extension members allowed.
      properties:
        type:
          title: Type
          type: string
        title:
          title: Title
          type: string
        status:
          title: Status
          type: integer
        detail:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Detail
        instance:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Instance
        errors:
          anyOf:
          - items:
              $ref: '#/components/schemas/FieldError'
            type: array
          - type: 'null'
          default: null
          title: Errors
      required:
      - type
      - title
      - status
      title: Problem
      type: object
  securitySchemes:
    HTTPBearer:
      type: http
      description: An API key from HAVSIM_API_KEYS
      scheme: bearer
